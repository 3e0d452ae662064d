# The acquisition firmware (avr-gcc / avr-libc) and its hardware-in-the-loop harness
# (libsimavr). `make` builds both; `make flash PORT=/dev/ttyACM0` programs a board.
#
# Firmware variants (the rate, camera ratio and baud rate are build-time settings):
#   oitrack-fw.elf        250 Hz IMU, camera every 10th sample, 115200 baud (the paper)
#   oitrack-fw-1k.elf     1 kHz IMU, camera every 40th sample, 500000 baud
#   oitrack-fw-slow.elf   the 250 Hz firmware at 57600 baud: too slow, for the overflow test
#   oitrack-fw-wrap.elf   the 250 Hz firmware with its clock 3.3 s before the 2^32 µs wrap (test)
# Any other: make fw VARIANT=NAME IMU_RATE_HZ=.. CAM_EVERY=.. BAUD=..
BUILD   ?= build
MCU     := atmega2560
F_CPU   := 16000000UL
CC      := avr-gcc
SIZE    := avr-size
OBJCOPY := avr-objcopy
CFLAGS  := -mmcu=$(MCU) -DF_CPU=$(F_CPU) -Os -std=gnu99 -Wall -Wextra -Werror \
           -ffunction-sections -fdata-sections -g
LDFLAGS := -mmcu=$(MCU) -Wl,--gc-sections
SRCS    := $(wildcard src/*.c)
HDRS    := $(wildcard src/*.h)

HOSTCC  ?= cc
SIMAVR_CFLAGS := -I/usr/include/simavr
SIMAVR_LIBS   := -lsimavr -lutil

ELFS := $(BUILD)/oitrack-fw.elf $(BUILD)/oitrack-fw-1k.elf $(BUILD)/oitrack-fw-slow.elf $(BUILD)/oitrack-fw-wrap.elf
HIL  := $(BUILD)/oitrack-hil

.PHONY: all firmware hil check-tools flash size clean
all: check-tools firmware hil

check-tools:
	@command -v $(CC) >/dev/null || { echo "firmware: avr-gcc not found (apt-get install gcc-avr avr-libc binutils-avr)" >&2; exit 3; }
	@test -f /usr/include/simavr/sim_avr.h || { echo "firmware: simavr headers not found (apt-get install libsimavr-dev simavr)" >&2; exit 3; }

firmware: $(ELFS)
hil: $(HIL)

define variant
$(BUILD)/$(1).elf: $(SRCS) $(HDRS) Makefile
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) -DIMU_RATE_HZ=$(2) -DCAM_EVERY=$(3) -DBAUD=$(4)UL $(LDFLAGS) -o $$@ $(SRCS)
	@$(SIZE) --format=berkeley $$@
endef
$(eval $(call variant,oitrack-fw,250,10,115200))
$(eval $(call variant,oitrack-fw-1k,1000,40,500000))
$(eval $(call variant,oitrack-fw-slow,250,10,57600))
# The 250 Hz firmware whose clock starts 100 overflows (3.3 s) before its 2^32 µs wrap.
$(BUILD)/oitrack-fw-wrap.elf: $(SRCS) $(HDRS) Makefile
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) -DIMU_RATE_HZ=250 -DCAM_EVERY=10 -DBAUD=115200UL -DCLOCK_START_OVF=130972UL $(LDFLAGS) -o $@ $(SRCS)

$(BUILD)/%.hex: $(BUILD)/%.elf
	$(OBJCOPY) -O ihex -R .eeprom $< $@

$(HIL): hil/oitrack_hil.c Makefile
	@mkdir -p $(BUILD)
	$(HOSTCC) -O2 -std=gnu11 -Wall -Wextra $(SIMAVR_CFLAGS) -o $@ $< $(SIMAVR_LIBS)

size: $(ELFS)
	$(SIZE) -C --mcu=$(MCU) $(BUILD)/oitrack-fw.elf 2>/dev/null || $(SIZE) $(BUILD)/oitrack-fw.elf

PORT ?= /dev/ttyACM0
flash: $(BUILD)/oitrack-fw.hex
	avrdude -p m2560 -c wiring -P $(PORT) -b 115200 -D -U flash:w:$<:i

clean:
	rm -rf $(BUILD)
