/*
 * A C driver for the model of `impactgen new ball` (README, "Your first model"): ten bounces of
 * the ball with the generated library, one flight (ball_flight: the first guard reached, in
 * closed form) and one reset (ball_floor_reset: Newton's law) per bounce.
 *
 *   impactgen new ball
 *   impactgen derive ball.toml --out ball_gen
 *   cc -std=c99 -O2 -I ball_gen examples/ball_loop.c ball_gen/ball.c -lm -o ball_loop
 *   ./ball_loop
 *
 * prints, per bounce, its index, the impact time, the post-impact velocity and the energy.
 * tests/project/test_examples.py runs these commands and checks the times against the closed form of a
 * Newton ball and against `impactgen simulate`.
 */
#include <stdio.h>

#include "ball.h"

int main(void)
{
    /* the template's defaults, in the header's parameter order: m, g, r, e */
    const double p[BALL_NP] = {1.0, 9.81, 0.1, 0.8};
    double q[BALL_NQ] = {1.0}, qd[BALL_NQ] = {0.0}, t = 0.0;
    int k;
    for (k = 0; k < 10; ++k) {
        double t_hit, q1[BALL_NQ], qd1[BALL_NQ], qd_plus[BALL_NQ], energy;
        int guard, status;
        status = ball_flight(q, qd, NULL, p, &t_hit, q1, qd1, &guard);
        if (status != IMPACTGEN_OK) {
            fprintf(stderr, "bounce %d: the flight returned status %d\n", k, status);
            return 1;
        }
        status = ball_floor_reset(q1, qd1, NULL, NULL, p, qd_plus);
        if (status != IMPACTGEN_OK) {
            fprintf(stderr, "bounce %d: the reset returned status %d\n", k, status);
            return 1;
        }
        t += t_hit;
        q[0] = q1[0];
        qd[0] = qd_plus[0];
        (void)ball_energy(q, qd, p, &energy);
        printf("%d %.17g %.17g %.17g\n", k, t, qd[0], energy);
    }
    return 0;
}
