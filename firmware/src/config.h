/* Build-time configuration of the acquisition firmware (override with make VAR=...). */
#ifndef OITRACK_FW_CONFIG_H
#define OITRACK_FW_CONFIG_H

#ifndef F_CPU
#define F_CPU 16000000UL
#endif

/* Nominal IMU rate. The ADIS16355 paces the samples itself (data-ready), so this
 * only chooses its sample-period register (see adis16355.c) and goes into the banner. */
#ifndef IMU_RATE_HZ
#define IMU_RATE_HZ 250
#endif

/* One camera exposure every CAM_EVERY IMU samples (10: 250 Hz / 25 Hz; 40: 1 kHz / 25 Hz). */
#ifndef CAM_EVERY
#define CAM_EVERY 10
#endif

/* Serial link, 8N1. 115200 carries 250 Hz + 25 Hz (7.3 kB/s); a 1 kHz IMU needs more
 * (25.3 kB/s): 500000 is exact at 16 MHz, unlike 460800 (-7.8 % / +8.5 %). */
#ifndef BAUD
#define BAUD 115200UL
#endif

/* Transmit ring buffer (bytes). Must hold a few camera frames (52 B) plus IMU frames. */
#ifndef TX_RING
#define TX_RING 1024
#endif

/* Cameras behind the I2C switch, channels 0 and 1, and blob slots per camera. */
#define N_CAMERAS 2
#define N_SLOTS 4

#define FW_VERSION "1.0"

#endif
