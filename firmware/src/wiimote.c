/* The Wiimote's IR camera (PixArt) unsoldered on its own board, I2C address 0x58,
 * two of them behind a TCA9548A-style switch (address 0x70; one control byte, bit i
 * connects downstream channel i), since both sensors have the same address.
 * Extended mode (3): register 0x36 returns a status byte, then 4 blob records of
 * 3 bytes: x[7:0], y[7:0], y[9:8]<<6 | x[9:8]<<4 | size[3:0]; an empty slot is all 0xFF.
 * Coordinates are pixels of a 1024 x 768 image. */
#include <avr/io.h>
#include <avr/wdt.h>
#include <util/delay.h>
#include "fw.h"

#define SWITCH_ADDR 0x70
#define WII_ADDR 0x58
#define WII_DATA 0x36
#define WII_READ_LEN 13

/* Sensitivity blocks 1 (registers 0x00..0x08) and 2 (0x1A..0x1B): WiiBrew's level 3,
 * the Wii's own default. */
static const uint8_t sens1[10] = {0x00, 0x02, 0x00, 0x00, 0x71, 0x01, 0x00, 0xAA, 0x00, 0x64};
static const uint8_t sens2[3] = {0x1A, 0x63, 0x03};

uint8_t wii_select(uint8_t channel)
{
    uint8_t mask = (uint8_t)(1u << channel);
    return twi_write(SWITCH_ADDR, &mask, 1);
}

static uint8_t put2(uint8_t reg, uint8_t val)
{
    uint8_t b[2] = {reg, val};
    return twi_write(WII_ADDR, b, 2);
}

static void pause(void)
{
    /* The sensor wants time between configuration writes (10 ms, as the usual recipe). */
    for (uint8_t i = 0; i < 10; i++) { _delay_ms(1); wdt_reset(); }
}

uint8_t wii_init(void)
{
    uint8_t r;
    if ((r = put2(0x30, 0x01)) != TWI_OK) return r;   /* control: configuration on */
    pause();
    if ((r = twi_write(WII_ADDR, sens1, sizeof sens1)) != TWI_OK) return r;
    pause();
    if ((r = twi_write(WII_ADDR, sens2, sizeof sens2)) != TWI_OK) return r;
    pause();
    if ((r = put2(0x33, 0x03)) != TWI_OK) return r;   /* mode 3: extended, 3 bytes a blob */
    pause();
    return put2(0x30, 0x08);                           /* control: run */
}

void wii_empty(struct blob out[N_SLOTS])
{
    for (uint8_t s = 0; s < N_SLOTS; s++) { out[s].x = 0xFFFF; out[s].y = 0xFFFF; out[s].size = 0; }
}

uint8_t wii_read(struct blob out[N_SLOTS])
{
    uint8_t reg = WII_DATA, b[WII_READ_LEN];
    uint8_t r = twi_write(WII_ADDR, &reg, 1);
    if (r == TWI_OK) r = twi_read(WII_ADDR, b, WII_READ_LEN);
    if (r != TWI_OK) { wii_empty(out); return r; }
    for (uint8_t s = 0; s < N_SLOTS; s++) {
        const uint8_t *p = b + 1 + 3 * s;
        uint16_t x = p[0] | ((uint16_t)(p[2] & 0x30) << 4);
        uint16_t y = p[1] | ((uint16_t)(p[2] & 0xC0) << 2);
        if (y == 0x3FF) {   /* all ones: no blob (y is at most 767 otherwise) */
            out[s].x = out[s].y = 0xFFFF;
            out[s].size = 0;
        } else {
            /* A sensor pixel index is the pixel's centre: the wire's 1/16 px is ×16. */
            out[s].x = (uint16_t)(x << 4);
            out[s].y = (uint16_t)(y << 4);
            out[s].size = p[2] & 0x0F;
        }
    }
    return TWI_OK;
}
