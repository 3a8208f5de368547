/*
 * A minimal shift-actuator (SAC) side of the CAN contract, built on the C code that
 * `cantools generate_c_source --node SAC --use-round` writes from dbc/spring_amt.dbc.
 * It is what an actuator ECU's firmware does with each frame: unpack the TCU's TCU_ShiftCmd and
 * check its E2E protection, and pack SAC_Status with its E2E protection (AUTOSAR E2E profile 2:
 * CRC8-H2F, polynomial 0x2F, over bytes 1..DLC-1 followed by data_id_list[counter]; the 4-bit
 * alive counter in the low nibble of byte 1).
 *
 *   driver pack-sac-status COUNTER STATE POSITION_M VELOCITY_M_S FORCE_N DATA_IDS
 *   driver unpack-shift-cmd HEX DATA_IDS
 *
 * (--node SAC generates exactly these directions: pack for what SAC sends, unpack for what
 * it receives.)
 *
 * DATA_IDS: the message's 16 data IDs, comma separated (DBC attribute E2EDataIdList).
 * pack-sac-status prints the payload as hex; unpack-shift-cmd prints `name=value` lines (physical values,
 * %.17g) and `e2e=ok|bad`. Exit status 0 on success, 2 on bad arguments or a bad frame.
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "spring_amt.h"

#define DATA_ID_COUNT 16

static int parse_data_ids(const char *text, uint8_t data_ids[DATA_ID_COUNT])
{
    int count = 0;
    const char *cursor = text;
    while (*cursor != '\0' && count < DATA_ID_COUNT) {
        char *end;
        unsigned long value = strtoul(cursor, &end, 0);
        if (end == cursor || value > 0xFF) {
            return -1;
        }
        data_ids[count++] = (uint8_t)value;
        cursor = (*end == ',') ? end + 1 : end;
    }
    return (count == DATA_ID_COUNT && *cursor == '\0') ? 0 : -1;
}

/* CRC8-H2F (AUTOSAR "CRC8 0x2F"): init 0xFF, final XOR 0xFF, no reflection. */
static uint8_t crc8_h2f(const uint8_t *data, size_t length)
{
    uint8_t crc = 0xFF;
    for (size_t i = 0; i < length; i++) {
        crc ^= data[i];
        for (int bit = 0; bit < 8; bit++) {
            crc = (uint8_t)((crc & 0x80u) ? ((unsigned)crc << 1) ^ 0x2Fu : (unsigned)crc << 1);
        }
    }
    return (uint8_t)(crc ^ 0xFF);
}

static uint8_t profile2_crc(const uint8_t *payload, size_t length, const uint8_t data_ids[])
{
    uint8_t buffer[64 + 1];
    size_t body = length - 1;
    memcpy(buffer, payload + 1, body);
    buffer[body] = data_ids[payload[1] & 0x0F];
    return crc8_h2f(buffer, body + 1);
}

static void print_hex(const uint8_t *payload, size_t length)
{
    for (size_t i = 0; i < length; i++) {
        printf("%02X", payload[i]);
    }
    printf("\n");
}

static int parse_hex(const char *text, uint8_t *payload, size_t length)
{
    if (strlen(text) != 2 * length) {
        return -1;
    }
    for (size_t i = 0; i < length; i++) {
        unsigned int byte;
        if (sscanf(text + 2 * i, "%2x", &byte) != 1) {
            return -1;
        }
        payload[i] = (uint8_t)byte;
    }
    return 0;
}

static int usage(void)
{
    fprintf(stderr, "usage: driver pack-sac-status COUNTER STATE POSITION_M VELOCITY_M_S "
                    "FORCE_N DATA_IDS | unpack-shift-cmd HEX DATA_IDS\n");
    return 2;
}

int main(int argc, char **argv)
{
    uint8_t data_ids[DATA_ID_COUNT];
    if (argc < 3 || parse_data_ids(argv[argc - 1], data_ids) != 0) {
        return usage();
    }
    const char *mode = argv[1];

    if (strcmp(mode, "pack-sac-status") == 0 && argc == 8) {
        struct spring_amt_sac_status_t msg;
        uint8_t payload[SPRING_AMT_SAC_STATUS_LENGTH];
        spring_amt_sac_status_init(&msg);
        msg.sac_status_counter = (uint8_t)(atoi(argv[2]) & 0x0F);
        msg.actuator_state = spring_amt_sac_status_actuator_state_encode(atof(argv[3]));
        msg.sleeve_position_m = spring_amt_sac_status_sleeve_position_m_encode(atof(argv[4]));
        msg.sleeve_velocity_m_s = spring_amt_sac_status_sleeve_velocity_m_s_encode(atof(argv[5]));
        msg.shift_force_actual_n = spring_amt_sac_status_shift_force_actual_n_encode(atof(argv[6]));
        if (spring_amt_sac_status_pack(payload, &msg, sizeof payload) != (int)sizeof payload) {
            return 2;
        }
        payload[0] = profile2_crc(payload, sizeof payload, data_ids);
        print_hex(payload, sizeof payload);
        return 0;
    }
    if (strcmp(mode, "unpack-shift-cmd") == 0 && argc == 4) {
        struct spring_amt_tcu_shift_cmd_t msg;
        uint8_t payload[SPRING_AMT_TCU_SHIFT_CMD_LENGTH];
        if (parse_hex(argv[2], payload, sizeof payload) != 0 ||
            spring_amt_tcu_shift_cmd_unpack(&msg, payload, sizeof payload) != 0) {
            return 2;
        }
        printf("TCU_ShiftCmd_CRC=%u\n", msg.tcu_shift_cmd_crc);
        printf("TCU_ShiftCmd_Counter=%u\n", msg.tcu_shift_cmd_counter);
        printf("ShiftActuatorEnable=%.17g\n", spring_amt_tcu_shift_cmd_shift_actuator_enable_decode(msg.shift_actuator_enable));
        printf("ShiftForceRequest_N=%.17g\n", spring_amt_tcu_shift_cmd_shift_force_request_n_decode(msg.shift_force_request_n));
        printf("e2e=%s\n", payload[0] == profile2_crc(payload, sizeof payload, data_ids) ? "ok" : "bad");
        return 0;
    }
    return usage();
}
