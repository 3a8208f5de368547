"""The CAN layer both sides use: DBC codec, E2E protection, RX supervision, cyclic TX, buses."""
