/* The Pioneer kinematic robot (x' = V cos theta, y' = V sin theta, theta' = W) on a circle of
 * 1 m radius at 0.2 m/s, driven by the paper's C2 controller emitted by `labc emit --lang c`.
 *
 * The plant is the model's own derivative (pioneer_kinematic_derivative, emitted beside the
 * controller) integrated by fourth-order Runge-Kutta, ten substeps per 0.1 s sample, and the
 * commands are held within the robot's declared limits (pioneer_kinematic_input_limits). The
 * robot starts 0.5 m outside the circle, facing away from it. Every 5 s the program prints the
 * time, the pose, the command and the distance to the reference; it exits with status 1 if the
 * controller fails a step or the robot is not within 5 mm of the reference after 60 s.
 *
 * What it shows: the first commands are at the limits; the robot joins the circle within about
 * 10 s and then stays 1.2 mm off it, a steady offset: the design assumes the Euler model
 * (straight chords between samples), the simulated robot drives arcs. */

#include <math.h>
#include <stdio.h>

#include "pioneer_kinematic.h"

#define PERIOD 0.1
#define SUBSTEPS 10
#define RADIUS 1.0
#define SPEED 0.2

/* The reference on the circle at time t. */
static void circle(double t, double z[PIONEER_KINEMATIC_NT]) {
    const double phase = SPEED / RADIUS * t;
    z[0] = RADIUS * cos(phase);
    z[1] = RADIUS * sin(phase);
}

/* x += h f(x, u), by one Runge-Kutta step of the model's own dynamics. */
static void rk4(double x[PIONEER_KINEMATIC_NX], const double u[PIONEER_KINEMATIC_NU], double h) {
    double k[4][PIONEER_KINEMATIC_NX];
    double tmp[PIONEER_KINEMATIC_NX];
    const double weight[3] = {0.5, 0.5, 1.0};
    int s, i;
    pioneer_kinematic_derivative(x, u, k[0]);
    for (s = 0; s < 3; s++) {
        for (i = 0; i < PIONEER_KINEMATIC_NX; i++) {
            tmp[i] = x[i] + weight[s] * h * k[s][i];
        }
        pioneer_kinematic_derivative(tmp, u, k[s + 1]);
    }
    for (i = 0; i < PIONEER_KINEMATIC_NX; i++) {
        x[i] += h / 6.0 * (k[0][i] + 2.0 * k[1][i] + 2.0 * k[2][i] + k[3][i]);
    }
}

int main(void) {
    pioneer_kinematic_controller ctl;
    const pioneer_kinematic_gains gains = {0.5, 0.5, 0.5};
    double x[PIONEER_KINEMATIC_NX] = {RADIUS + 0.5, 0.0, -1.5707963267948966};
    double u[PIONEER_KINEMATIC_NU];
    double now[PIONEER_KINEMATIC_NT], next[PIONEER_KINEMATIC_NT];
    double error = 0.0;
    int n, s, j;
    pioneer_kinematic_status status =
        pioneer_kinematic_init(&ctl, &gains, PERIOD, PIONEER_KINEMATIC_DEFAULT_EXTRAPOLATION);
    if (status != PIONEER_KINEMATIC_OK) {
        fprintf(stderr, "init: %s\n", pioneer_kinematic_status_name(status));
        return 1;
    }
    printf("%6s %8s %8s %8s %7s %7s %9s\n", "t [s]", "x [m]", "y [m]", "theta", "V", "W",
           "error [m]");
    for (n = 0; n <= 600; n++) {
        const double t = n * PERIOD;
        circle(t, now);
        circle(t + PERIOD, next);
        error = hypot(x[0] - now[0], x[1] - now[1]);
        status = pioneer_kinematic_step(&ctl, x, now, next, u);
        if (status != PIONEER_KINEMATIC_OK) {
            fprintf(stderr, "step %d: %s\n", n, pioneer_kinematic_status_name(status));
            return 1;
        }
        for (j = 0; j < PIONEER_KINEMATIC_NU; j++) {
            const double limit = pioneer_kinematic_input_limits[j];
            u[j] = u[j] > limit ? limit : (u[j] < -limit ? -limit : u[j]);
        }
        if (n % 50 == 0) {
            printf("%6.1f %8.4f %8.4f %8.4f %7.4f %7.4f %9.2e\n", t, x[0], x[1], x[2], u[0], u[1],
                   error);
        }
        for (s = 0; s < SUBSTEPS; s++) {
            rk4(x, u, PERIOD / SUBSTEPS);
        }
    }
    printf("distance to the reference after 60 s: %.2e m\n", error);
    return error < 5e-3 ? 0 : 1;
}
