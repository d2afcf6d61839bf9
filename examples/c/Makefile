# The paper's C2 controller of the Pioneer robot, emitted as C99 by `labc emit --lang c`, in a
# small C program that drives a simulated robot around a circle.
#
#   make          # emits the controller into $(OUT), builds and runs the simulation
#   make clean
#
# LABC is how labc is run (the workspace's CLI by default); OUT is where every generated file
# goes. Nothing but a C99 compiler and <math.h> is needed to build the emitted files.

LABC ?= cargo run --quiet --manifest-path ../../Cargo.toml --
OUT ?= build
CC ?= cc
CFLAGS ?= -std=c99 -O2 -Wall -Wextra -Werror -pedantic -Wshadow
MODELS := ../../labc-models/src/pioneer.rs

all: run

$(OUT)/pioneer_kinematic.c $(OUT)/pioneer_kinematic.h: $(MODELS)
	mkdir -p $(OUT)
	$(LABC) emit $(MODELS) --model PioneerKinematic --lang c --out $(OUT)/pioneer_kinematic.c

$(OUT)/circle: main.c $(OUT)/pioneer_kinematic.c $(OUT)/pioneer_kinematic.h
	$(CC) $(CFLAGS) -I$(OUT) -o $@ main.c $(OUT)/pioneer_kinematic.c -lm

run: $(OUT)/circle
	$(OUT)/circle

clean:
	rm -rf $(OUT)

.PHONY: all run clean
