/* oitrack-hil: the acquisition firmware's ELF in a simulated ATmega2560 (libsimavr)
 * at 16 MHz, with simulated peripherals answering from a sensor trace:
 *   - an ADIS16355 on the SPI (mode 3, 16-bit transfers under CS = PB0) whose data-ready
 *     (DIO1) drives PL1 = ICP5 at each trace sample instant;
 *   - a TCA9548A-style I2C switch (0x70) with a Wiimote IR sensor (0x58) on channels 0
 *     and 1, serving the blobs of the latest exposure in the trace;
 *   - USART0 out to a file and optionally to a file descriptor (a pseudo-terminal).
 * It measures the CPU budget on the firmware's busy pins (PB7: IMU sample, PB6: camera
 * read) in simulated cycles and writes a JSON summary.
 *
 * simavr 1.6 (Debian 12) clocks every SPI byte at a fixed 100 µs and every TWI bit at
 * 1 µs whatever the prescalers say, so the harness takes over SPDR and TWCR and models
 * both buses with the timing the registers ask for (SPI: 8 clocks of F_CPU/div a byte;
 * TWI: SCL = F_CPU / (16 + 2·TWBR·4^TWPS), 9 bit times a byte).
 *
 * Trace file (little-endian): "OITRACE1", u32 n_imu, u32 n_cam, u8 cameras, u8 slots,
 * u16 0; n_imu × {u32 t_us, i16 gx gy gz ax ay az}; n_cam × {u32 t_us, cameras·slots ×
 * {u16 x, u16 y, u8 size}} with x, y sensor pixels (0..1023 × 0..767; 0xFFFF: empty)
 * and size 0..15. t_us counts from the first IMU sample. */
#define _GNU_SOURCE
#include <errno.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>
#include <pty.h>
#include <termios.h>

#include <sim_avr.h>
#include <sim_elf.h>
#include <sim_io.h>
#include <sim_irq.h>
#include <sim_cycle_timers.h>
#include <avr_ioport.h>
#include <avr_uart.h>

#define F_CPU 16000000u
#define CYC_PER_US 16u

/* ATmega2560 data-space addresses and bits (avr-libc's iomxx0_1.h). */
#define A_SPCR 0x4C
#define A_SPSR 0x4D
#define A_SPDR 0x4E
#define A_TWBR 0xB8
#define A_TWSR 0xB9
#define A_TWDR 0xBB
#define A_TWCR 0xBC
#define A_PINK 0x106
#define SPIF 0x80
#define TWINT 0x80
#define TWEA 0x40
#define TWSTA 0x20
#define TWSTO 0x10
#define TWEN 0x04

#define MAXCAM 2
#define MAXSLOT 4

/* ---------------------------------------------------------------- trace */
struct imu_rec { uint32_t t_us; int16_t v[6]; };
struct cam_rec { uint32_t t_us; uint16_t x[MAXCAM][MAXSLOT], y[MAXCAM][MAXSLOT]; uint8_t s[MAXCAM][MAXSLOT]; };
static struct imu_rec *imu;
static struct cam_rec *cam;
static uint32_t n_imu, n_cam;
static unsigned n_cams, n_slots;

static uint32_t rd32(const uint8_t *p) { return p[0] | p[1] << 8 | p[2] << 16 | (uint32_t)p[3] << 24; }
static uint16_t rd16(const uint8_t *p) { return (uint16_t)(p[0] | p[1] << 8); }

static void load_trace(const char *path)
{
    FILE *f = fopen(path, "rb");
    if (!f) { fprintf(stderr, "oitrack-hil: %s: %s\n", path, strerror(errno)); exit(2); }
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    uint8_t *b = malloc((size_t)n);
    if (!b || fread(b, 1, (size_t)n, f) != (size_t)n) { fprintf(stderr, "oitrack-hil: %s: short read\n", path); exit(2); }
    fclose(f);
    if (n < 20 || memcmp(b, "OITRACE1", 8)) { fprintf(stderr, "oitrack-hil: %s: not a trace\n", path); exit(2); }
    n_imu = rd32(b + 8); n_cam = rd32(b + 12); n_cams = b[16]; n_slots = b[17];
    if (n_cams > MAXCAM || n_slots > MAXSLOT) { fprintf(stderr, "oitrack-hil: trace: at most 2 cameras, 4 slots\n"); exit(2); }
    size_t camsz = 4 + 5u * n_cams * n_slots;
    if ((size_t)n != 20 + 16u * n_imu + camsz * n_cam) { fprintf(stderr, "oitrack-hil: %s: size mismatch\n", path); exit(2); }
    imu = calloc(n_imu + 1, sizeof *imu);
    cam = calloc(n_cam + 1, sizeof *cam);
    const uint8_t *p = b + 20;
    for (uint32_t i = 0; i < n_imu; i++, p += 16) {
        imu[i].t_us = rd32(p);
        for (int k = 0; k < 6; k++) imu[i].v[k] = (int16_t)rd16(p + 4 + 2 * k);
    }
    for (uint32_t i = 0; i < n_cam; i++) {
        cam[i].t_us = rd32(p); p += 4;
        for (unsigned c = 0; c < n_cams; c++)
            for (unsigned s = 0; s < n_slots; s++, p += 5) {
                cam[i].x[c][s] = rd16(p); cam[i].y[c][s] = rd16(p + 2); cam[i].s[c][s] = p[4];
            }
    }
    free(b);
}

/* ---------------------------------------------------------------- options, stats */
static avr_t *avr;
static avr_cycle_count_t t0_cyc;          /* cycle of trace sample 0 */
static double start_ms = 400, tail_ms = 100;
struct window { int cam; double t0, t1; };
static struct window nack[8];
static int n_nack;
static double alarm_t0 = -1, alarm_t1 = -1, hang_at = -1, stale_t0 = -1, stale_t1 = -1;
static struct window hold[8];
static int n_hold;
static uint64_t twi_held, stale_edges;
static int hang_done;

struct stat_acc { uint64_t n, sum, min, max; };
static void acc(struct stat_acc *a, uint64_t v)
{
    if (!a->n || v < a->min) a->min = v;
    if (v > a->max) a->max = v;
    a->n++; a->sum += v;
}
static struct stat_acc st_imu_busy, st_cam_busy, st_dr_latency;
static uint64_t dr_edges, uart_bytes, resets, spi_transfers, spi_mode_errors, spi_stall_short, spi_fast;
static uint64_t twi_nacks, twi_conflicts, reset_cycle[16];
static uint32_t spi_sclk_max, twi_scl_max;
static avr_cycle_count_t cyc_of(double t_s) { return t0_cyc + (avr_cycle_count_t)(t_s * F_CPU + 0.5); }
static double t_of(avr_cycle_count_t c) { return ((double)c - (double)t0_cyc) / F_CPU; }

/* ---------------------------------------------------------------- UART out */
static FILE *out;
static avr_cycle_count_t last_uart_cycle;
static int out_fd = -1;
static uint8_t fdbuf[512];
static size_t fdlen;

static void fd_flush(void)
{
    size_t off = 0;
    while (off < fdlen) {
        ssize_t w = write(out_fd, fdbuf + off, fdlen - off);
        if (w < 0) {
            if (errno == EINTR) continue;
            if (errno == EAGAIN) { usleep(1000); continue; }
            out_fd = -1;   /* the reader went away: keep simulating into the file */
            break;
        }
        off += (size_t)w;
    }
    fdlen = 0;
}

static void uart_out(struct avr_irq_t *irq, uint32_t v, void *param)
{
    (void)irq; (void)param;
    uint8_t b = (uint8_t)v;
    fputc(b, out);
    uart_bytes++;
    last_uart_cycle = avr->cycle;
    if (out_fd >= 0) {
        fdbuf[fdlen++] = b;
        if (fdlen == sizeof fdbuf) fd_flush();
    }
}

/* ---------------------------------------------------------------- ADIS16355 */
static uint16_t adis_reg[64];           /* by byte address; 16-bit registers at even ones */
static uint8_t adis_nd[64];
static uint32_t cur_sample;            /* index of the sample in the output registers */
static uint16_t spi_mosi, spi_out;     /* this transfer's command; the word being sent */
static int spi_byte, cs_low;
static uint8_t spi_rx;
static avr_cycle_count_t cs_rise;

static uint16_t adis_word(uint8_t a)
{
    a &= 0x3E;
    if (a >= 0x04 && a <= 0x0E) {
        uint16_t w = (uint16_t)(adis_reg[a] & 0x3FFF);
        if (adis_nd[a]) w |= 0x8000;
        if (adis_reg[0x3C]) w |= 0x4000;
        adis_nd[a] = 0;
        return w;
    }
    return adis_reg[a];
}

static void adis_frame_done(void)
{
    uint8_t a = (uint8_t)(spi_mosi >> 8);
    if (a & 0x80) {   /* write: one byte of a register */
        uint8_t r = a & 0x3F;
        if (r & 1) adis_reg[r & 0x3E] = (uint16_t)((adis_reg[r & 0x3E] & 0x00FF) | (spi_mosi & 0xFF) << 8);
        else adis_reg[r] = (uint16_t)((adis_reg[r] & 0xFF00) | (spi_mosi & 0xFF));
        spi_out = 0;
    } else {
        spi_out = adis_word(a);
    }
}

static void cs_changed(struct avr_irq_t *irq, uint32_t v, void *param)
{
    (void)irq; (void)param;
    if (!v && !cs_low) {
        cs_low = 1; spi_byte = 0; spi_mosi = 0;
        if (cs_rise && avr->cycle - cs_rise < 9 * CYC_PER_US) {   /* t_STALL */
            spi_stall_short++;
            if (getenv("HIL_DEBUG")) fprintf(stderr, "stall short at %.6f s\n", t_of(avr->cycle));
        }
    } else if (v && cs_low) {
        cs_low = 0; cs_rise = avr->cycle;
        if (spi_byte == 2) { adis_frame_done(); spi_transfers++; }
    }
}

static avr_cycle_count_t spi_done(avr_t *a, avr_cycle_count_t when, void *param)
{
    (void)when; (void)param;
    a->data[A_SPSR] |= SPIF;
    return 0;
}

static void spdr_write(avr_t *a, avr_io_addr_t addr, uint8_t v, void *param)
{
    (void)addr; (void)param;
    uint8_t spcr = a->data[A_SPCR];
    a->data[A_SPSR] &= (uint8_t)~SPIF;
    static const unsigned divs[4] = {4, 16, 64, 128};
    unsigned div = divs[spcr & 3];
    if (a->data[A_SPSR] & 1) div /= 2;
    uint32_t sclk = F_CPU / div;
    if (sclk > spi_sclk_max) spi_sclk_max = sclk;
    if (sclk > 1000000u) spi_fast++;
    uint8_t miso = 0xFF;
    if (cs_low) {
        if ((spcr & 0x0C) != 0x0C) spi_mode_errors++;   /* not CPOL = CPHA = 1 */
        if (spi_byte < 2) {
            miso = spi_byte == 0 ? (uint8_t)(spi_out >> 8) : (uint8_t)spi_out;
            spi_mosi = (uint16_t)(spi_mosi << 8 | v);
        }
        spi_byte++;
    }
    spi_rx = miso;
    avr_cycle_timer_register(a, 8u * div, spi_done, NULL);
}

static uint8_t spdr_read(avr_t *a, avr_io_addr_t addr, void *param)
{
    (void)addr; (void)param;
    a->data[A_SPSR] &= (uint8_t)~SPIF;
    return spi_rx;
}

/* ---------------------------------------------------------------- I2C: switch, Wiimotes */
/* The sensors' frame grid (see cam_reset_pin). */
static unsigned cam_every = 10;
static int grid_pending, grid_set;
static uint32_t grid_k0, last_dr_k;

struct wii {
    uint8_t reg[256];
    uint8_t ptr, configured_seen, first_byte;
    uint64_t reads, init_writes;
    uint8_t snap[16];
};
static struct wii wii[MAXCAM];
static uint8_t sw_mask;
static int tw_started, tw_addr_phase, tw_rd, tw_target;   /* target: -1 none, 0x70, or camera index */
static int tw_rd_idx;
static uint8_t tw_status, tw_rx;

static int wii_configured(const struct wii *w) { return w->reg[0x30] == 0x08 && w->reg[0x33] == 0x03; }

static int in_window(const struct window *w, int n, int c)
{
    double t = t_of(avr->cycle);
    for (int i = 0; i < n; i++)
        if (w[i].cam == c && t >= w[i].t0 && t < w[i].t1) return 1;
    return 0;
}
static int nacking(int c) { return in_window(nack, n_nack, c); }
/* A sensor that holds SCL low (clock stretching without end) once addressed. */
static int holding(int c) { return c >= 0 && c < MAXCAM && in_window(hold, n_hold, c); }

static void wii_snapshot(int c)
{
    struct wii *w = &wii[c];
    memset(w->snap, 0xFF, sizeof w->snap);
    if (!wii_configured(w)) { memset(w->snap, 0, sizeof w->snap); return; }
    /* The latest exposure: the last sample instant of the frame grid at or before now. */
    w->snap[0] = 0;
    if (!grid_set || last_dr_k < grid_k0 || (unsigned)c >= n_cams) return;
    uint32_t k = grid_k0 + (last_dr_k - grid_k0) / cam_every * cam_every;
    uint32_t te = imu[k].t_us;
    long lo = -1;
    for (long a = 0, b = (long)n_cam - 1; a <= b;) {
        long m = (a + b) / 2;
        if (cam[m].t_us == te) { lo = m; break; }
        if (cam[m].t_us < te) a = m + 1; else b = m - 1;
    }
    if (lo < 0) return;   /* the trace has no exposure there: no blobs */
    for (unsigned s = 0; s < n_slots; s++) {
        uint8_t *p = w->snap + 1 + 3 * s;
        uint16_t x = cam[lo].x[c][s], y = cam[lo].y[c][s];
        if (x == 0xFFFF) continue;   /* stays 0xFF 0xFF 0xFF */
        p[0] = (uint8_t)x; p[1] = (uint8_t)y;
        p[2] = (uint8_t)((y >> 8 & 3) << 6 | (x >> 8 & 3) << 4 | (cam[lo].s[c][s] & 0x0F));
    }
}

static int camera_on_bus(void)
{
    int c = -1, n = 0;
    for (unsigned i = 0; i < MAXCAM; i++)
        if (sw_mask & (1u << i)) { c = (int)i; n++; }
    if (n > 1) twi_conflicts++;
    return c;
}

static int tw_address(uint8_t sla)
{
    int addr = sla >> 1;
    tw_rd = sla & 1;
    tw_target = -1;
    if (addr == 0x70) { tw_target = 0x70; return 1; }
    if (addr == 0x58) {
        int c = camera_on_bus();
        if (c < 0 || nacking(c)) return 0;
        tw_target = c;
        wii[c].first_byte = 1;
        if (tw_rd) { wii_snapshot(c); tw_rd_idx = 0; wii[c].reads++; }
        return 1;
    }
    return 0;
}

static int tw_write_byte(uint8_t b)
{
    if (tw_target == 0x70) { sw_mask = b; return 1; }
    if (tw_target < 0) return 0;
    struct wii *w = &wii[tw_target];
    if (w->first_byte) { w->ptr = b; w->first_byte = 0; }
    else { w->reg[w->ptr++] = b; w->init_writes++; }
    return 1;
}

static uint8_t tw_read_byte(void)
{
    if (tw_target == 0x70) return sw_mask;
    if (tw_target < 0) return 0xFF;
    struct wii *w = &wii[tw_target];
    uint8_t v = w->ptr == 0x36 ? (tw_rd_idx < 16 ? w->snap[tw_rd_idx] : 0xFF) : w->reg[(uint8_t)(w->ptr + tw_rd_idx)];
    tw_rd_idx++;
    return v;
}

static avr_cycle_count_t twi_done(avr_t *a, avr_cycle_count_t when, void *param)
{
    (void)when; (void)param;
    if (tw_status == 0x50 || tw_status == 0x58) a->data[A_TWDR] = tw_rx;
    a->data[A_TWSR] = (uint8_t)((a->data[A_TWSR] & 3) | tw_status);
    a->data[A_TWCR] |= TWINT;
    return 0;
}

static avr_cycle_count_t twi_stop_done(avr_t *a, avr_cycle_count_t when, void *param)
{
    (void)when; (void)param;
    a->data[A_TWCR] &= (uint8_t)~TWSTO;
    a->data[A_TWSR] = (uint8_t)((a->data[A_TWSR] & 3) | 0xF8);
    return 0;
}

static void twcr_write(avr_t *a, avr_io_addr_t addr, uint8_t v, void *param)
{
    (void)addr; (void)param;
    uint8_t old = a->data[A_TWCR];
    if (!(v & TWEN)) {
        avr_cycle_timer_cancel(a, twi_done, NULL);
        a->data[A_TWCR] = (uint8_t)(v & ~TWINT);
        tw_started = 0; tw_target = -1;
        return;
    }
    if (!(v & TWINT)) { a->data[A_TWCR] = (uint8_t)((v & ~TWINT) | (old & TWINT)); return; }
    a->data[A_TWCR] = (uint8_t)(v & ~TWINT);
    unsigned ps = 1u << (2 * (a->data[A_TWSR] & 3));
    uint32_t bit = 16u + 2u * a->data[A_TWBR] * ps;
    uint32_t scl = F_CPU / bit;
    if (scl > twi_scl_max) twi_scl_max = scl;
    if (v & TWSTO) {
        tw_started = 0; tw_target = -1;
        avr_cycle_timer_register(a, bit, twi_stop_done, NULL);
        return;
    }
    uint32_t dur = 9 * bit;
    if (v & TWSTA) {
        tw_status = tw_started ? 0x10 : 0x08;
        tw_started = 1; tw_addr_phase = 1;
        dur = bit;
    } else if (tw_addr_phase) {
        tw_addr_phase = 0;
        int ack = tw_address(a->data[A_TWDR]);
        if (!ack) twi_nacks++;
        tw_status = tw_rd ? (ack ? 0x40 : 0x48) : (ack ? 0x18 : 0x20);
    } else if (holding(tw_target)) {
        twi_held++;
        return;   /* SCL held low: the byte never completes, TWINT never comes */
    } else if (!tw_rd) {
        tw_status = tw_write_byte(a->data[A_TWDR]) ? 0x28 : 0x30;
    } else {
        tw_rx = tw_read_byte();
        tw_status = (v & TWEA) ? 0x50 : 0x58;
    }
    avr_cycle_timer_register(a, dur, twi_done, NULL);
}

/* The sensors' frame timing: they start it when their (common) reset is released and
 * expose every cam_every-th IMU sample instant from the first one after that (the HIL's
 * model of sensors synchronised with the IMU). */

static void cam_reset_pin(struct avr_irq_t *irq, uint32_t v, void *param)
{
    (void)irq; (void)param;
    if (!v) {
        for (int c = 0; c < MAXCAM; c++) memset(wii[c].reg, 0, sizeof wii[c].reg);   /* held in reset */
        grid_set = grid_pending = 0;
    } else {
        grid_pending = 1;
    }
}

/* ---------------------------------------------------------------- IMU data-ready, faults */
static avr_irq_t *irq_dr, *irq_hang;
static avr_cycle_count_t dr_cycle;

static void load_sample(uint32_t k)
{
    cur_sample = k;
    for (int i = 0; i < 6; i++) {
        adis_reg[0x04 + 2 * i] = (uint16_t)imu[k].v[i];
        adis_nd[0x04 + 2 * i] = 1;
    }
    double t = imu[k].t_us * 1e-6;
    adis_reg[0x3C] = (alarm_t0 >= 0 && t >= alarm_t0 && t < alarm_t1) ? 0x0100 : 0;
}

static avr_cycle_count_t dr_fall(avr_t *a, avr_cycle_count_t when, void *param)
{
    (void)a; (void)when; (void)param;
    avr_raise_irq(irq_dr, 0);
    return 0;
}

static avr_cycle_count_t dr_rise(avr_t *a, avr_cycle_count_t when, void *param)
{
    (void)param;
    uint32_t k = cur_sample;
    /* The output registers update and data-ready rises at the sample instant; in a
     * --stale window data-ready pulses without new registers (ND stays clear). */
    double ts = imu[k].t_us * 1e-6;
    if (stale_t0 >= 0 && ts >= stale_t0 && ts < stale_t1) stale_edges++;
    else load_sample(k);
    last_dr_k = k;
    if (grid_pending) { grid_k0 = k; grid_pending = 0; grid_set = 1; }
    avr_raise_irq(irq_dr, 1);
    dr_cycle = when;
    dr_edges++;
    avr_cycle_timer_register(a, 100 * CYC_PER_US, dr_fall, NULL);
    if (out_fd >= 0 && fdlen) fd_flush();
    if (k + 1 < n_imu) {
        cur_sample = k + 1;
        return cyc_of(imu[k + 1].t_us * 1e-6);
    }
    return 0;
}

static void schedule_from_now(void)
{
    /* The next trace sample at or after now (after a reset: the chip missed the others). */
    uint32_t k = 0;
    while (k < n_imu && cyc_of(imu[k].t_us * 1e-6) < avr->cycle) k++;
    if (k < n_imu) {
        cur_sample = k;
        avr_cycle_timer_register(avr, cyc_of(imu[k].t_us * 1e-6) - avr->cycle, dr_rise, NULL);
    }
}

static avr_cycle_count_t hang_now(avr_t *a, avr_cycle_count_t when, void *param)
{
    (void)a; (void)when; (void)param;
    avr_raise_irq(irq_hang, 0);   /* the jumper: PK7 to ground */
    hang_done = 1;
    return 0;
}


/* ---------------------------------------------------------------- busy pins */
static avr_cycle_count_t imu_busy_since, cam_busy_since;
static void imu_busy(struct avr_irq_t *irq, uint32_t v, void *param)
{
    (void)irq; (void)param;
    if (v) {
        imu_busy_since = avr->cycle;
        if (dr_cycle) { acc(&st_dr_latency, avr->cycle - dr_cycle); dr_cycle = 0; }
    } else if (imu_busy_since) {
        acc(&st_imu_busy, avr->cycle - imu_busy_since);
        imu_busy_since = 0;
    }
}
static void cam_busy(struct avr_irq_t *irq, uint32_t v, void *param)
{
    (void)irq; (void)param;
    if (v) cam_busy_since = avr->cycle;
    else if (cam_busy_since) { acc(&st_cam_busy, avr->cycle - cam_busy_since); cam_busy_since = 0; }
}

/* ---------------------------------------------------------------- reset */
static void (*core_reset)(struct avr_t *);
static int booted;

static void after_reset(void)
{
    /* avr_reset() cleared the I/O registers and every cycle timer. */
    avr->data[A_PINK] |= 0x80;   /* the pull-up holds the lock-up jumper open ... */
    avr_raise_irq(irq_hang, 1);  /* ... the jumper is gone after the reset */
    memset(adis_reg, 0, sizeof adis_reg);
    memset(adis_nd, 0, sizeof adis_nd);
    spi_out = 0; spi_byte = 0; cs_low = 0;
    tw_started = 0; tw_target = -1; sw_mask = 0;
    grid_set = grid_pending = 0;
    imu_busy_since = cam_busy_since = 0; dr_cycle = 0;
    if (booted) schedule_from_now();
    avr_raise_irq(irq_dr, 0);
}

static void hil_reset(struct avr_t *a)
{
    if (core_reset) core_reset(a);
    if (booted && resets < 16) reset_cycle[resets] = a->cycle;
    if (booted) resets++;
    after_reset();
}

static void nosleep(avr_t *a, avr_cycle_count_t how_long) { (void)a; (void)how_long; }

static void override_io(avr_io_addr_t addr, avr_io_write_t w, avr_io_read_t r)
{
    avr_io_addr_t i = AVR_DATA_TO_IO(addr);
    if (w) { avr->io[i].w.c = w; avr->io[i].w.param = NULL; }
    if (r) { avr->io[i].r.c = r; avr->io[i].r.param = NULL; }
}

static void usage(void)
{
    fprintf(stderr,
            "usage: oitrack-hil --elf FW.elf --trace TRACE.bin --out STREAM.bin [--fd N] [--stats FILE.json]\n"
            "                   [--cam-every N] [--start-ms MS] [--tail-ms MS] [--nack CAM:T0:T1] [--hold CAM:T0:T1]\n"
            "                   [--alarm T0:T1] [--stale T0:T1] [--hang-at T]\n"
            "                   [--realtime] [--pty]\n"
            "--pty: also send the UART into a new pseudo-terminal, its path printed first on stdout.\n"
            "Times T are seconds after the trace's first IMU sample.\n");
    exit(2);
}

static void print_acc(FILE *f, const char *name, const struct stat_acc *a, int last)
{
    fprintf(f, "  \"%s\": {\"n\": %llu, \"mean\": %.2f, \"min\": %llu, \"max\": %llu}%s\n", name,
            (unsigned long long)a->n, a->n ? (double)a->sum / (double)a->n : 0.0,
            (unsigned long long)a->min, (unsigned long long)a->max, last ? "" : ",");
}

int main(int argc, char **argv)
{
    const char *elf = NULL, *trace = NULL, *outp = NULL, *statsp = NULL;
    int realtime = 0, want_pty = 0, pty_slave = -1;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!strcmp(a, "--realtime")) { realtime = 1; continue; }
        if (!strcmp(a, "--pty")) { want_pty = 1; continue; }
        if (!v) usage();
        i++;
        if (!strcmp(a, "--elf")) elf = v;
        else if (!strcmp(a, "--trace")) trace = v;
        else if (!strcmp(a, "--out")) outp = v;
        else if (!strcmp(a, "--fd")) out_fd = atoi(v);
        else if (!strcmp(a, "--stats")) statsp = v;
        else if (!strcmp(a, "--start-ms")) start_ms = atof(v);
        else if (!strcmp(a, "--tail-ms")) tail_ms = atof(v);
        else if (!strcmp(a, "--hang-at")) hang_at = atof(v);
        else if (!strcmp(a, "--cam-every")) cam_every = (unsigned)atoi(v) ? (unsigned)atoi(v) : 1;
        else if (!strcmp(a, "--alarm")) { if (sscanf(v, "%lf:%lf", &alarm_t0, &alarm_t1) != 2) usage(); }
        else if (!strcmp(a, "--stale")) { if (sscanf(v, "%lf:%lf", &stale_t0, &stale_t1) != 2) usage(); }
        else if (!strcmp(a, "--hold")) {
            if (n_hold == 8 || sscanf(v, "%d:%lf:%lf", &hold[n_hold].cam, &hold[n_hold].t0, &hold[n_hold].t1) != 3) usage();
            n_hold++;
        }
        else if (!strcmp(a, "--nack")) {
            if (n_nack == 8 || sscanf(v, "%d:%lf:%lf", &nack[n_nack].cam, &nack[n_nack].t0, &nack[n_nack].t1) != 3) usage();
            n_nack++;
        } else usage();
    }
    if (!elf || !trace || !outp) usage();
    if (want_pty) {
        /* A pseudo-terminal like a USB serial port: raw, its slave's path first on stdout. */
        struct termios tio;
        if (openpty(&out_fd, &pty_slave, NULL, NULL, NULL) != 0) { perror("oitrack-hil: openpty"); return 2; }
        tcgetattr(pty_slave, &tio);
        cfmakeraw(&tio);
        tcsetattr(pty_slave, TCSANOW, &tio);
        printf("%s\n", ttyname(pty_slave));
        fflush(stdout);
    }
    load_trace(trace);
    if (!n_imu) { fprintf(stderr, "oitrack-hil: the trace has no IMU sample\n"); return 2; }
    out = fopen(outp, "wb");
    if (!out) { fprintf(stderr, "oitrack-hil: %s: %s\n", outp, strerror(errno)); return 2; }

    elf_firmware_t fw;
    memset(&fw, 0, sizeof fw);
    if (elf_read_firmware(elf, &fw) != 0) { fprintf(stderr, "oitrack-hil: %s: cannot read the ELF\n", elf); return 2; }
    avr = avr_make_mcu_by_name("atmega2560");
    if (!avr) { fprintf(stderr, "oitrack-hil: simavr has no atmega2560\n"); return 2; }
    avr_init(avr);
    avr->log = LOG_ERROR;
    avr->frequency = F_CPU;
    avr_load_firmware(avr, &fw);
    avr->frequency = F_CPU;
    if (!realtime) avr->sleep = nosleep;   /* sleep = jump to the next event, not wall time */

    override_io(A_SPDR, spdr_write, spdr_read);
    override_io(A_TWCR, twcr_write, NULL);

    uint32_t flags = 0;
    avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
    flags &= ~(uint32_t)AVR_UART_FLAG_STDIO;
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), uart_out, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('B'), 0), cs_changed, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('B'), 7), imu_busy, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('B'), 6), cam_busy, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('A'), 0), cam_reset_pin, NULL);
    irq_dr = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('L'), 1);
    irq_hang = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('K'), 7);
    tw_target = -1;

    core_reset = avr->reset;
    avr->reset = hil_reset;
    after_reset();
    booted = 1;

    t0_cyc = (avr_cycle_count_t)(start_ms * 1e3 * CYC_PER_US);
    cur_sample = 0;
    avr_cycle_timer_register(avr, cyc_of(imu[0].t_us * 1e-6) - avr->cycle, dr_rise, NULL);
    if (hang_at >= 0) avr_cycle_timer_register(avr, cyc_of(hang_at) - avr->cycle, hang_now, NULL);
    avr_cycle_count_t end = cyc_of(imu[n_imu - 1].t_us * 1e-6 + tail_ms * 1e-3);

    struct timespec w0, w1;
    clock_gettime(CLOCK_MONOTONIC, &w0);
    int state = cpu_Running;
    while (avr->cycle < end) {
        state = avr_run(avr);
        if (state == cpu_Done || state == cpu_Crashed) break;
    }
    /* The trace is over (no more samples): let the UART drain so that the stream ends
     * on a frame boundary, as when a device stops sampling (at most 2 s more). */
    while (state != cpu_Done && state != cpu_Crashed && avr->cycle < end + 2 * (avr_cycle_count_t)F_CPU &&
           avr->cycle - last_uart_cycle < 5000 * CYC_PER_US)
        state = avr_run(avr);
    clock_gettime(CLOCK_MONOTONIC, &w1);
    if (out_fd >= 0 && fdlen) fd_flush();
    fclose(out);
    if (pty_slave >= 0) {
        tcdrain(out_fd);
        close(out_fd);   /* the reader sees the port go away */
        close(pty_slave);
    }
    double wall = (double)(w1.tv_sec - w0.tv_sec) + 1e-9 * (double)(w1.tv_nsec - w0.tv_nsec);
    if (state == cpu_Crashed) fprintf(stderr, "oitrack-hil: the firmware crashed at cycle %llu\n", (unsigned long long)avr->cycle);

    FILE *sf = statsp ? fopen(statsp, "w") : stdout;
    if (!sf) { fprintf(stderr, "oitrack-hil: %s: %s\n", statsp, strerror(errno)); return 2; }
    fprintf(sf, "{\n  \"f_cpu\": %u,\n  \"cycles\": %llu,\n  \"sim_s\": %.6f,\n  \"wall_s\": %.3f,\n", F_CPU,
            (unsigned long long)avr->cycle, (double)avr->cycle / F_CPU, wall);
    fprintf(sf, "  \"trace_start_cycle\": %llu,\n  \"crashed\": %s,\n  \"dr_edges\": %llu,\n  \"uart_bytes\": %llu,\n",
            (unsigned long long)t0_cyc, state == cpu_Crashed ? "true" : "false", (unsigned long long)dr_edges,
            (unsigned long long)uart_bytes);
    fprintf(sf, "  \"resets\": %llu,\n  \"reset_s\": [", (unsigned long long)resets);
    for (uint64_t i = 0; i < resets && i < 16; i++) fprintf(sf, "%s%.6f", i ? ", " : "", t_of(reset_cycle[i]));
    fprintf(sf, "],\n");
    print_acc(sf, "imu_busy_cycles", &st_imu_busy, 0);
    print_acc(sf, "cam_busy_cycles", &st_cam_busy, 0);
    print_acc(sf, "dr_to_isr_cycles", &st_dr_latency, 0);
    fprintf(sf, "  \"spi\": {\"transfers\": %llu, \"sclk_max_hz\": %u, \"above_1mhz\": %llu, \"mode_errors\": %llu, "
                "\"stall_short\": %llu, \"smpl_prd\": %u, \"msc_ctrl\": %u},\n",
            (unsigned long long)spi_transfers, spi_sclk_max, (unsigned long long)spi_fast,
            (unsigned long long)spi_mode_errors, (unsigned long long)spi_stall_short, adis_reg[0x36] & 0xFF,
            adis_reg[0x34] & 0xFF);
    fprintf(sf, "  \"twi\": {\"scl_max_hz\": %u, \"nacks\": %llu, \"conflicts\": %llu, \"held\": %llu},\n",
            twi_scl_max, (unsigned long long)twi_nacks, (unsigned long long)twi_conflicts, (unsigned long long)twi_held);
    fprintf(sf, "  \"stale_edges\": %llu,\n", (unsigned long long)stale_edges);
    fprintf(sf, "  \"cameras\": [");
    for (int c = 0; c < MAXCAM; c++)
        fprintf(sf, "%s{\"configured\": %s, \"reads\": %llu, \"sens1\": \"%02x%02x%02x%02x%02x%02x%02x%02x%02x\", "
                    "\"sens2\": \"%02x%02x\", \"mode\": %u}", c ? ", " : "", wii_configured(&wii[c]) ? "true" : "false",
                (unsigned long long)wii[c].reads, wii[c].reg[0], wii[c].reg[1], wii[c].reg[2], wii[c].reg[3],
                wii[c].reg[4], wii[c].reg[5], wii[c].reg[6], wii[c].reg[7], wii[c].reg[8], wii[c].reg[0x1A],
                wii[c].reg[0x1B], wii[c].reg[0x33]);
    fprintf(sf, "],\n  \"hang_injected\": %s\n}\n", hang_done ? "true" : "false");
    if (sf != stdout) fclose(sf);
    avr_terminate(avr);
    return state == cpu_Crashed ? 1 : 0;
}
