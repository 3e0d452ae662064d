/* Polled TWI master at 400 kHz. Every wait for TWINT is bounded (TWI_STEP_US), so a
 * sensor that holds the bus or never answers costs a bounded time, never a hang:
 * the peripheral is then reset and the caller gets TWI_TIMEOUT. */
#include <avr/io.h>
#include "fw.h"

#define TWI_STEP_US 1000u   /* a byte at 400 kHz is 22.5 µs; room for the IMU interrupt (0.3 ms) and stretching */

#define ST_START 0x08
#define ST_RESTART 0x10
#define ST_SLAW_ACK 0x18
#define ST_SLAW_NACK 0x20
#define ST_DATA_ACK 0x28
#define ST_SLAR_ACK 0x40
#define ST_SLAR_NACK 0x48
#define ST_RX_ACK 0x50
#define ST_RX_NACK 0x58

void twi_init(void)
{
    PORTD |= _BV(PD0) | _BV(PD1);   /* weak internal pull-ups; the board has 4.7 kΩ */
    TWSR = 0;                        /* prescaler 1 */
    TWBR = (uint8_t)((F_CPU / 400000UL - 16) / 2);   /* 12: 400 kHz */
    TWCR = _BV(TWEN);
}

static void recover(void)
{
    TWCR = 0;            /* drop the bus, reset the TWI state machine */
    TWCR = _BV(TWEN);
}

/* Runs one bus step; returns the status, or 0xFF on a timeout. */
static uint8_t step(uint8_t cr)
{
    TWCR = cr | _BV(TWINT) | _BV(TWEN);
    uint32_t t0 = clock_us();
    while (!(TWCR & _BV(TWINT))) {
        if (clock_us() - t0 > TWI_STEP_US) {
            recover();
            return 0xFF;
        }
    }
    return TWSR & 0xF8;
}

static void stop(void)
{
    TWCR = _BV(TWINT) | _BV(TWEN) | _BV(TWSTO);
    uint32_t t0 = clock_us();
    while (TWCR & _BV(TWSTO)) {
        if (clock_us() - t0 > TWI_STEP_US) {
            recover();
            return;
        }
    }
}

static uint8_t start(uint8_t sla_rw)
{
    uint8_t st = step(_BV(TWSTA));
    if (st == 0xFF) return TWI_TIMEOUT;
    if (st != ST_START && st != ST_RESTART) { stop(); return TWI_BUS; }
    TWDR = sla_rw;
    st = step(0);
    if (st == 0xFF) return TWI_TIMEOUT;
    if (st == ST_SLAW_ACK || st == ST_SLAR_ACK) return TWI_OK;
    stop();
    return (st == ST_SLAW_NACK || st == ST_SLAR_NACK) ? TWI_NACK : TWI_BUS;
}

uint8_t twi_write(uint8_t addr, const uint8_t *d, uint8_t n)
{
    uint8_t r = start((uint8_t)(addr << 1));
    if (r != TWI_OK) return r;
    for (uint8_t i = 0; i < n; i++) {
        TWDR = d[i];
        uint8_t st = step(0);
        if (st == 0xFF) return TWI_TIMEOUT;
        if (st != ST_DATA_ACK) { stop(); return TWI_NACK; }
    }
    stop();
    return TWI_OK;
}

uint8_t twi_read(uint8_t addr, uint8_t *d, uint8_t n)
{
    uint8_t r = start((uint8_t)((addr << 1) | 1));
    if (r != TWI_OK) return r;
    for (uint8_t i = 0; i < n; i++) {
        uint8_t last = i + 1 == n;
        uint8_t st = step(last ? 0 : _BV(TWEA));   /* ACK all but the last byte */
        if (st == 0xFF) return TWI_TIMEOUT;
        if (st != (last ? ST_RX_NACK : ST_RX_ACK)) { stop(); return TWI_BUS; }
        d[i] = TWDR;
    }
    stop();
    return TWI_OK;
}
