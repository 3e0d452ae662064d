/* USART0 (the Mega's USB serial, pins D0/D1) sending wire-protocol frames from a ring
 * buffer emptied by the data-register-empty interrupt. A frame is queued whole or not
 * at all, so an overrun shows on the host as a seq gap, never as a torn frame. */
#include <avr/io.h>
#include <avr/interrupt.h>
#include <util/atomic.h>
#include <util/crc16.h>
#include "fw.h"

#if (TX_RING & (TX_RING - 1)) != 0
#error "TX_RING must be a power of two"
#endif

#define RESERVE 160

static uint8_t ring[TX_RING];
static volatile uint16_t head, tail;   /* head: next write, tail: next send */
volatile uint16_t uart_dropped;

void uart_init(void)
{
    /* Double speed (U2X): 115200 is 117647 (+2.1 %), 500000 and 1000000 are exact.
     * The frame format first, the divider last (simavr derives its byte time when
     * UBRR is written). */
    UCSR0A = _BV(U2X0);
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);   /* 8N1 */
    UBRR0 = (uint16_t)((F_CPU + 4UL * BAUD) / (8UL * BAUD) - 1);
    UCSR0B = _BV(TXEN0);
}

ISR(USART0_UDRE_vect)
{
    uint16_t t = tail;
    if (t == head) {
        UCSR0B &= ~_BV(UDRIE0);
        return;
    }
    UDR0 = ring[t];
    tail = (t + 1) & (TX_RING - 1);
}

uint16_t uart_used(void)
{
    uint16_t u;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { u = (head - tail) & (TX_RING - 1); }
    return u;
}

/* CRC-16/CCITT-FALSE: avr-libc's XMODEM update is the same polynomial (0x1021, MSB
 * first, no reflection); CCITT-FALSE only starts it at 0xFFFF instead of 0. */
static uint16_t crc_bytes(uint16_t crc, const uint8_t *p, uint8_t n)
{
    while (n--)
        crc = _crc_xmodem_update(crc, *p++);
    return crc;
}

uint8_t wire_send(uint8_t type, uint16_t seq, uint32_t t_us, const uint8_t *payload, uint8_t n)
{
    uint8_t hdr[10] = {0xA5, 0x5A, type, n, (uint8_t)seq, (uint8_t)(seq >> 8),
                       (uint8_t)t_us, (uint8_t)(t_us >> 8), (uint8_t)(t_us >> 16), (uint8_t)(t_us >> 24)};
    uint16_t crc = crc_bytes(0xFFFF, hdr + 2, 8);
    crc = crc_bytes(crc, payload, n);
    uint16_t len = 12u + n;
    uint8_t ok = 0;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        uint16_t h = head;
        uint16_t used = (h - tail) & (TX_RING - 1);
        /* IMU frames leave RESERVE bytes free: on an overloaded link IMU samples are
         * dropped first, and CAMERA frames (the filter's corrections) and TEXT (the
         * overrun warning) still get through. */
        uint16_t room = type == WIRE_IMU ? TX_RING - 1 - RESERVE : TX_RING - 1;
        if (used + len <= room) {
            for (uint8_t i = 0; i < 10; i++) { ring[h] = hdr[i]; h = (h + 1) & (TX_RING - 1); }
            for (uint8_t i = 0; i < n; i++) { ring[h] = payload[i]; h = (h + 1) & (TX_RING - 1); }
            ring[h] = (uint8_t)crc; h = (h + 1) & (TX_RING - 1);
            ring[h] = (uint8_t)(crc >> 8); h = (h + 1) & (TX_RING - 1);
            head = h;
            UCSR0B |= _BV(UDRIE0);
            ok = 1;
        } else {
            uart_dropped++;
        }
    }
    return ok;
}
