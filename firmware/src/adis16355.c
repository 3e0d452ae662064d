/* ADIS16355 on the hardware SPI: mode 3 (CPOL = 1, CPHA = 1), F_CPU/16 = 1 MHz, below
 * the sensor's SCLK limit in both its normal and fast modes. A transfer is 16 bits
 * under CS; a read command returns its register in the *next* transfer, so six
 * output registers take seven transfers. Output words: bit 15 ND (new data since
 * the last read), bit 14 EA (an alarm or error flag in STATUS), bits 13..0 the
 * value, 14-bit two's complement. */
#include <avr/io.h>
#include <util/delay.h>
#include "fw.h"

#define R_FLASH_CNT 0x00
#define R_XGYRO 0x04   /* then YGYRO 0x06, ZGYRO 0x08, XACCL 0x0A, YACCL 0x0C, ZACCL 0x0E */
#define R_MSC_CTRL 0x34
#define R_SMPL_PRD 0x36
#define R_STATUS 0x3C

#define CS_PORT PORTB
#define CS_BIT PB0     /* D53, also SS: as an output it keeps the SPI in master mode */

/* Stall between transfers: the data sheet's t_STALL (9 µs in fast mode) plus margin. */
#define STALL_US 10

/* Sample period t_S = t_B·(NS + 1) with t_B = 0.61035 ms (SMPL_PRD bit 7 clear): the
 * sensor runs at 1638.4 / (NS + 1) Hz; NS is the nearest to IMU_RATE_HZ, at least 1. */
#define NS_RAW ((16384L + 5L * IMU_RATE_HZ) / (10L * IMU_RATE_HZ) - 1)
#define SMPL_NS (NS_RAW < 1 ? 1 : NS_RAW > 127 ? 127 : NS_RAW)

/* MSC_CTRL: data-ready on DIO1 (bit 0 clear), active high (bit 1), enabled (bit 2). */
#define MSC_DATA_READY 0x06

static uint16_t xfer(uint16_t out)
{
    CS_PORT &= ~_BV(CS_BIT);
    SPDR = (uint8_t)(out >> 8);
    while (!(SPSR & _BV(SPIF))) {}
    uint8_t hi = SPDR;
    SPDR = (uint8_t)out;
    while (!(SPSR & _BV(SPIF))) {}
    uint8_t lo = SPDR;
    CS_PORT |= _BV(CS_BIT);
    _delay_us(STALL_US);
    return ((uint16_t)hi << 8) | lo;
}

static void write_reg(uint8_t reg, uint8_t val) { xfer(((uint16_t)(0x80 | reg) << 8) | val); }

static uint16_t read_reg(uint8_t reg)
{
    xfer((uint16_t)reg << 8);
    return xfer((uint16_t)R_FLASH_CNT << 8);
}

uint8_t adis_smpl_prd(void) { return (uint8_t)SMPL_NS; }

void adis_init(void)
{
    CS_PORT |= _BV(CS_BIT);                   /* CS high before it becomes an output: no glitch */
    DDRB |= _BV(PB0) | _BV(PB1) | _BV(PB2);   /* CS, SCK, MOSI out; MISO in */
    SPCR = _BV(SPE) | _BV(MSTR) | _BV(CPOL) | _BV(CPHA) | _BV(SPR0);   /* mode 3, /16 */
    SPSR = 0;
    write_reg(R_SMPL_PRD, (uint8_t)SMPL_NS);
    write_reg(R_MSC_CTRL, MSC_DATA_READY);
}

uint8_t adis_check(void)
{
    return (read_reg(R_SMPL_PRD) & 0xFF) == (uint8_t)SMPL_NS &&
           (read_reg(R_MSC_CTRL) & 0xFF) == MSC_DATA_READY;
}

void adis_read(struct imu_sample *s)
{
    uint16_t w = xfer((uint16_t)R_XGYRO << 8);   /* answers the previous command: ignored */
    uint8_t nd = 1, ea = 0;
    for (uint8_t i = 0; i < 6; i++) {
        uint8_t next = i < 5 ? (uint8_t)(R_XGYRO + 2 * (i + 1)) : R_FLASH_CNT;
        w = xfer((uint16_t)next << 8);
        nd &= (uint8_t)(w >> 15);
        ea |= (uint8_t)((w >> 14) & 1);
        s->v[i] = (int16_t)(w << 2) >> 2;   /* sign-extend the 14-bit value */
    }
    s->stale = !nd;
    s->alarm = ea;
}

uint16_t adis_status(void) { return read_reg(R_STATUS); }
