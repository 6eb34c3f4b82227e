# Telemetry/streaming profiling: build/tsasim-prof is the simulator harness (the same objects as
# build/tsasim) plus a PC-sampling cycle timer (host/sim/prof/pcprof.c, enabled by
# $TSA_PCPROF_OUT), hooked in by wrapping avr_init / avr_reset at link time.
SIM_PROF_BIN := $(BUILD)/tsasim-prof
SIM_PROF_OBJ := $(BUILD)/sim/prof/pcprof.o

.PHONY: sim-prof
sim-prof: $(SIM_PROF_BIN)

$(SIM_PROF_OBJ): host/sim/prof/pcprof.c mk/telem.mk | sysdeps
	@mkdir -p $(dir $@)
	gcc $(SIM_CFLAGS) -Werror -c -o $@ $<

$(SIM_PROF_BIN): $(SIM_OBJ) $(SIM_SHARED_OBJ) $(SIM_PROF_OBJ)
	gcc -o $@ $^ -Wl,--wrap=avr_init,--wrap=avr_reset $(SIM_LIBS)

BENCH_DEPS += sim-prof
# tests/test_hold_profile.py runs the hold tick on it
TEST_DEPS += sim-prof

# The firmware again with -g added (GCC's code does not depend on -g): the same instructions at
# the same addresses, plus the line tables addr2line needs to name inlined functions.
FW_PROF_DIR := $(BUILD)/firmware-prof
FW_PROF_ELF := $(FW_PROF_DIR)/tsa_firmware.elf
FW_PROF_OBJS := $(patsubst %,$(FW_PROF_DIR)/obj/%.o,$(FW_SOURCES))

.PHONY: firmware-prof
firmware-prof: $(FW_PROF_ELF)

$(FW_PROF_DIR)/obj/%.c.o: %.c platformio.ini scripts/pio_flags.py
	@mkdir -p $(dir $@)
	avr-gcc $(FW_CFLAGS) -gdwarf-4 -MMD -MP -c $< -o $@

$(FW_PROF_DIR)/obj/%.cpp.o: %.cpp platformio.ini scripts/pio_flags.py
	@mkdir -p $(dir $@)
	avr-g++ $(FW_CXXFLAGS) -gdwarf-4 -MMD -MP -c $< -o $@

$(FW_PROF_ELF): $(FW_PROF_OBJS)
	avr-g++ $(FW_LDFLAGS) -gdwarf-4 $(FW_PROF_OBJS) -o $@ -lm

-include $(FW_PROF_OBJS:.o=.d)

BENCH_DEPS += firmware-prof
# tests/test_fwprofile.py checks bench/fwprofile.py's categories against its functions
TEST_DEPS += firmware-prof
