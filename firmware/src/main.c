/* oitrack acquisition firmware: ATmega2560 (Arduino Mega 2560) reading an ADIS16355
 * IMU over SPI and two Wiimote IR cameras over I2C, sending wire-protocol v1
 * (../../shared/spec/wire-protocol.md) on USART0.
 *
 * Timing is data-ready driven: the IMU's DIO1 data-ready edge is captured by Timer5's
 * input capture (ICP5), which stamps the sample instant in hardware; the capture
 * interrupt then reads the six output registers and queues the IMU frame. Every
 * CAM_EVERY-th sample is also the camera exposure instant: the main loop reads both
 * cameras and sends the CAMERA frame stamped with that instant. The main loop sleeps
 * (idle) when there is nothing to do and feeds the watchdog. */
#include <avr/io.h>
#include <avr/interrupt.h>
#include <avr/pgmspace.h>
#include <avr/sleep.h>
#include <avr/wdt.h>
#include <util/atomic.h>
#include <util/delay.h>
#include <stdarg.h>
#include <stdio.h>
#include "fw.h"

/* Debug/measurement pins: high while the IMU sample / the camera read is handled
 * (a logic analyser, or the HIL harness, measures the CPU budget on them). */
#define PIN_IMU_BUSY PB7   /* D13 (the board's LED) */
#define PIN_CAM_BUSY PB6   /* D12 */
/* Lock-up test jumper: A15 (PK7) pulled low makes the main loop stop feeding the
 * watchdog, to prove the reset path. Internal pull-up: open means run. */
#define PIN_HANG PK7
/* Camera reset, active low, both sensors: D22 (PA0). */
#define PIN_CAM_RESET PA0

static uint8_t reset_cause __attribute__((section(".noinit")));

/* After a watchdog reset the watchdog stays on with its shortest timeout: switch it
 * off before C start-up code can run into it, and keep the cause for the banner. */
void early_init(void) __attribute__((naked, used, section(".init3")));
void early_init(void)
{
    reset_cause = MCUSR;
    MCUSR = 0;
    wdt_disable();
}

static uint16_t seq_imu, seq_cam, seq_text;

/* Set by the capture interrupt, consumed by the main loop. */
static volatile uint8_t cam_due;
static volatile uint32_t cam_t_us;
static volatile uint16_t imu_stale, imu_alarms;
static volatile uint16_t imu_alarm_status;
static volatile uint8_t cam_phase_pending, cam_running, cameras_ready;
static uint8_t cam_countdown;

/* A TEXT frame; the format lives in flash (PSTR). */
static void text_P(const char *fmt, ...)
{
    char buf[160];
    va_list ap;
    va_start(ap, fmt);
    int n = vsnprintf_P(buf, sizeof buf, fmt, ap);
    va_end(ap);
    if (n < 0) return;
    if (n >= (int)sizeof buf) n = sizeof buf - 1;
    uint16_t s;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { s = seq_text++; }
    wire_send(WIRE_TEXT, s, clock_us(), (const uint8_t *)buf, (uint8_t)n);
}

ISR(TIMER5_CAPT_vect)
{
    PORTB |= _BV(PIN_IMU_BUSY);
    uint32_t t = clock_capture_us(ICR5);
    struct imu_sample s;
    adis_read(&s);
    if (s.alarm) {
        imu_alarms++;
        imu_alarm_status = adis_status();
    }
    if (s.stale) {
        /* No new data since the last read: the same sample again, not sent. */
        imu_stale++;
    } else {
        uint8_t p[12];
        for (uint8_t i = 0; i < 6; i++) { p[2 * i] = (uint8_t)s.v[i]; p[2 * i + 1] = (uint8_t)(s.v[i] >> 8); }
        wire_send(WIRE_IMU, seq_imu++, t, p, sizeof p);
    }
    /* The cameras expose every CAM_EVERY-th sample, counted from the first sample
     * after their reset was released (they start their frame timing there). */
    if (cam_phase_pending) {
        cam_phase_pending = 0;
        cam_countdown = 0;
        cam_running = 1;
    }
    if (cam_running) {
        if (cam_countdown == 0) {
            cam_countdown = CAM_EVERY - 1;
            cam_t_us = t;
            cam_due = cameras_ready;
        } else {
            cam_countdown--;
        }
    }
    PORTB &= ~_BV(PIN_IMU_BUSY);
}

static const char *twi_err(uint8_t r)
{
    return r == TWI_NACK ? "NACK" : r == TWI_TIMEOUT ? "timeout" : "bus error";
}

static const char *cause_text(uint8_t c)
{
    if (c & _BV(WDRF)) return "watchdog";
    if (c & _BV(BORF)) return "brown-out";
    if (c & _BV(EXTRF)) return "external";
    if (c & _BV(PORF)) return "power-on";
    return "restart";
}

/* Per camera: answering, and when to try again if not. */
static uint8_t cam_ok[N_CAMERAS];
static uint32_t cam_retry_us[N_CAMERAS];
static uint16_t cam_failures[N_CAMERAS];

#define CAM_RETRY_US 1000000UL   /* a silent camera is re-initialised at most once a second */

static uint8_t camera_init(uint8_t c)
{
    uint8_t r = wii_select(c);
    if (r == TWI_OK) r = wii_init();
    cam_ok[c] = r == TWI_OK;
    cam_retry_us[c] = clock_us() + CAM_RETRY_US;
    return r;
}

static void read_cameras(uint32_t t_exp)
{
    PORTB |= _BV(PIN_CAM_BUSY);
    struct blob b[N_CAMERAS][N_SLOTS];
    for (uint8_t c = 0; c < N_CAMERAS; c++) {
        wii_empty(b[c]);
        if (!cam_ok[c]) continue;
        uint8_t r = wii_select(c);
        if (r == TWI_OK) r = wii_read(b[c]);
        if (r != TWI_OK) {
            wii_empty(b[c]);
            cam_ok[c] = 0;
            cam_failures[c]++;
            cam_retry_us[c] = clock_us() + CAM_RETRY_US;
            text_P(PSTR("camera %u (I2C switch channel %u): %s, sending empty slots"), c, c, twi_err(r));
        }
    }
    uint8_t p[5 * N_CAMERAS * N_SLOTS], *q = p;
    for (uint8_t c = 0; c < N_CAMERAS; c++)
        for (uint8_t s = 0; s < N_SLOTS; s++) {
            *q++ = (uint8_t)b[c][s].x; *q++ = (uint8_t)(b[c][s].x >> 8);
            *q++ = (uint8_t)b[c][s].y; *q++ = (uint8_t)(b[c][s].y >> 8);
            *q++ = b[c][s].size;
        }
    wire_send(WIRE_CAMERA, seq_cam++, t_exp, p, sizeof p);
    /* A silent camera is re-initialised after the frame is out (it takes ~40 ms, less
     * than a camera period, so the next frame is still read from its own exposure),
     * one camera per frame. */
    for (uint8_t c = 0; c < N_CAMERAS; c++) {
        if (cam_ok[c] || (int32_t)(clock_us() - cam_retry_us[c]) < 0) continue;
        if (camera_init(c) == TWI_OK)
            text_P(PSTR("camera %u: answering again, re-initialised"), c);
        break;
    }
    PORTB &= ~_BV(PIN_CAM_BUSY);
}

int main(void)
{
    DDRB |= _BV(PIN_IMU_BUSY) | _BV(PIN_CAM_BUSY);
    PORTK |= _BV(PIN_HANG);
    DDRA |= _BV(PIN_CAM_RESET);   /* low: cameras held in reset */
    clock_init();
    uart_init();
    sei();

    /* The boot banner is the first frame after any reset (TEXT, seq 0). */
    text_P(PSTR("oitrack-fw " FW_VERSION " ATmega2560: ADIS16355 SMPL_PRD 0x%02x (nominal %u Hz), "
         "cameras every %u samples, %lu baud; reset: %s"),
         adis_smpl_prd(), (unsigned)IMU_RATE_HZ, (unsigned)CAM_EVERY, (unsigned long)BAUD,
         cause_text(reset_cause));
    wdt_enable(WDTO_500MS);

    /* The ADIS16355 needs its start-up time after power-on before it takes commands. */
    for (uint8_t i = 0; i < 150; i++) { _delay_ms(1); wdt_reset(); }
    adis_init();
    if (!adis_check())
        text_P(PSTR("IMU: SPI registers do not read back, ADIS16355 missing?"));

    /* IMU samples flow from here on; the cameras are set up meanwhile. */
    TIFR5 = _BV(ICF5);       /* forget an edge from before the set-up */
    TIMSK5 |= _BV(ICIE5);

    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        PORTA |= _BV(PIN_CAM_RESET);
        cam_phase_pending = 1;
    }
    for (uint8_t i = 0; i < 20; i++) { _delay_ms(1); wdt_reset(); }
    twi_init();
    for (uint8_t c = 0; c < N_CAMERAS; c++) {
        uint8_t r = camera_init(c);
        if (r != TWI_OK)
            text_P(PSTR("camera %u (I2C switch channel %u): %s at initialisation, sending empty slots"), c, c, twi_err(r));
    }
    cameras_ready = 1;

    uint16_t dropped_told = 0, stale_told = 0, alarms_told = 0;
    uint32_t next_drop = 0, next_stale = 0, next_alarm = 0;
    set_sleep_mode(SLEEP_MODE_IDLE);
    for (;;) {
        wdt_reset();
        if (!(PINK & _BV(PIN_HANG)))
            for (;;) {}   /* simulated lock-up: the watchdog resets the chip */
        if (cam_due) {
            uint32_t t;
            ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { t = cam_t_us; cam_due = 0; }
            read_cameras(t);
        }
        /* Warnings: at once, then at most once a second each while it goes on. */
        uint32_t now = clock_us();
        uint16_t d, st, al, status;
        ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { d = uart_dropped; st = imu_stale; al = imu_alarms; status = imu_alarm_status; }
        if (al != alarms_told && (int32_t)(now - next_alarm) >= 0) {
            text_P(PSTR("IMU alarm: STATUS 0x%04x in %u samples"), status, (unsigned)(uint16_t)(al - alarms_told));
            alarms_told = al;
            next_alarm = now + 1000000UL;
        }
        if (st != stale_told && (int32_t)(now - next_stale) >= 0) {
            text_P(PSTR("IMU: %u samples without new data (ND clear), not sent"), (unsigned)(uint16_t)(st - stale_told));
            stale_told = st;
            next_stale = now + 1000000UL;
        }
        if (d != dropped_told && (int32_t)(now - next_drop) >= 0) {
            text_P(PSTR("UART: transmit buffer full, %u frames dropped"), (unsigned)(uint16_t)(d - dropped_told));
            dropped_told = d;
            next_drop = now + 1000000UL;
        }
        cli();
        if (!cam_due) {
            sleep_enable();
            sei();
            sleep_cpu();
            sleep_disable();
        }
        sei();
    }
}
