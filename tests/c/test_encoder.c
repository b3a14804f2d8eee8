/* encoder_count / encoder_measure on non-finite positions (issue 14, defect 5): a NaN never reaches a
 * float-to-int conversion (this binary is built with -fsanitize=undefined -fno-sanitize-recover: UB would abort),
 * +-inf saturates, and the measured position of a non-finite input stays non-finite (so the FMU's divergence
 * check sees it). Finite inputs: round to the nearest count. */
#include <math.h>
#include <stdint.h>
#include "sensors/encoder.h"
#include "unit.h"

int main(void)
{
    const double res = 1e-3;
    CHECK(encoder_count(NAN, res) == 0);
    CHECK(encoder_count(-NAN, res) == 0);
    CHECK(encoder_count(INFINITY, res) == INT32_MAX);
    CHECK(encoder_count(-INFINITY, res) == INT32_MIN);
    CHECK(encoder_count(1e300, res) == INT32_MAX);
    CHECK(encoder_count(-1e300, res) == INT32_MIN);
    CHECK(encoder_count(0.5, NAN) == 0 && encoder_count(0.5, INFINITY) == 0 && encoder_count(0.5, -1.0) == 0);
    CHECK(isnan(encoder_measure(NAN, res)));
    CHECK(isinf(encoder_measure(INFINITY, res)) && encoder_measure(INFINITY, res) > 0.0);
    CHECK(isinf(encoder_measure(-INFINITY, res)) && encoder_measure(-INFINITY, res) < 0.0);
    CHECK(encoder_count(0.0123, res) == 12 && encoder_count(-0.0126, res) == -13);   /* nearest count */
    CHECK_CLOSE(encoder_measure(0.0123, res), 0.012, 1e-15);
    CHECK(encoder_measure(0.0123, 0.0) == 0.0123);                                    /* ideal sensor */
    return UNIT_DONE();
}
