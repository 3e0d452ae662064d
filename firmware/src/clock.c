/* The device clock: Timer5 free-running at F_CPU/8 = 2 MHz; an overflow every
 * 65536 ticks = 32768 µs = 2^15 µs, so µs = overflows·2^15 + ticks/2 wraps at 2^32 µs
 * exactly like the wire protocol's t_us. Input capture (ICP5, pin PL1) latches the
 * tick of the IMU's data-ready edge in hardware: the stamp does not depend on how
 * late the interrupt runs. */
#include <avr/io.h>
#include <avr/interrupt.h>
#include <util/atomic.h>
#include "fw.h"

/* CLOCK_START_OVF: a test build starts the clock just before its wrap-around. */
#ifndef CLOCK_START_OVF
#define CLOCK_START_OVF 0
#endif
static volatile uint32_t overflows = CLOCK_START_OVF;

ISR(TIMER5_OVF_vect) { overflows++; }

void clock_init(void)
{
    TCCR5A = 0;
    TCCR5B = _BV(ICES5) | _BV(CS51);   /* normal mode, capture on the rising edge, /8 */
    TIFR5 = _BV(TOV5) | _BV(ICF5);
    TIMSK5 = _BV(TOIE5);               /* capture interrupt enabled once the IMU is set up */
}

uint32_t clock_us(void)
{
    uint32_t o;
    uint16_t t;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        t = TCNT5;
        o = overflows;
        /* An overflow not yet counted: TCNT5 has wrapped, the ISR has not run. */
        if ((TIFR5 & _BV(TOV5)) && t < 0x8000)
            o++;
    }
    return (o << 15) + (t >> 1);
}

uint32_t clock_capture_us(uint16_t icr)
{
    uint32_t o = overflows;
    if ((TIFR5 & _BV(TOV5)) && icr < 0x8000)
        o++;
    return (o << 15) + (icr >> 1);
}
