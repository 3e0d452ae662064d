/* Interfaces between the firmware's modules. */
#ifndef OITRACK_FW_H
#define OITRACK_FW_H

#include <stdint.h>
#include "config.h"

/* clock.c: 32-bit microsecond clock, Timer5 at F_CPU/8 (0.5 µs ticks). */
void clock_init(void);
uint32_t clock_us(void);                 /* now; any context */
uint32_t clock_capture_us(uint16_t icr); /* an ICR5 value, inside TIMER5_CAPT_vect only */

/* uart.c: wire-protocol frames through an interrupt-driven ring buffer. */
enum { WIRE_IMU = 0x01, WIRE_CAMERA = 0x02, WIRE_TEXT = 0x04 };
void uart_init(void);
/* Encodes and queues one frame; a frame that does not fit is dropped whole (returns 0).
 * Safe in any context (atomic). */
uint8_t wire_send(uint8_t type, uint16_t seq, uint32_t t_us, const uint8_t *payload, uint8_t n);
extern volatile uint16_t uart_dropped;   /* frames dropped since boot */
uint16_t uart_used(void);                /* bytes queued now */

/* adis16355.c: the IMU on SPI (mode 3, 1 MHz). */
struct imu_sample {
    int16_t v[6];      /* gx gy gz ax ay az, counts */
    uint8_t stale;     /* some register had no new data (ND clear) */
    uint8_t alarm;     /* EA set on some register */
};
void adis_init(void);
uint8_t adis_check(void);                /* 1 if the sample-period register reads back */
void adis_read(struct imu_sample *s);    /* the six output registers */
uint16_t adis_status(void);              /* STATUS register (alarm causes) */
uint8_t adis_smpl_prd(void);             /* the value written to SMPL_PRD */

/* twi.c: polled I2C master at 400 kHz with a timeout on every bus step. */
enum { TWI_OK = 0, TWI_NACK = 1, TWI_TIMEOUT = 2, TWI_BUS = 3 };
void twi_init(void);
uint8_t twi_write(uint8_t addr, const uint8_t *d, uint8_t n);
uint8_t twi_read(uint8_t addr, uint8_t *d, uint8_t n);

/* wiimote.c: Wiimote IR sensors behind a TCA9548A switch. */
struct blob { uint16_t x, y; uint8_t size; };   /* x, y in 1/16 px; 0xFFFF: empty */
uint8_t wii_select(uint8_t channel);
uint8_t wii_init(void);                  /* the selected sensor */
uint8_t wii_read(struct blob out[N_SLOTS]);
void wii_empty(struct blob out[N_SLOTS]);

#endif
