/* The paper's base case from C: P = 1 s, no limits, distance 64 (the widths 1, 2, 4, 8 s),
 * planned with the public library, and Figure 2's peaks (pop 2 pi, crackle 2, snap 1, jerk 1,
 * acceleration 2, velocity 8, displacement 64; duration 16 s).
 *
 *   cc figure2.c $(pkg-config --cflags --libs cosim-trajectory) -o figure2 && ./figure2
 *
 * (PKG_CONFIG_PATH from `python -m cosim.capi --pkgconfig`; docs/planner.md, "From C and C++".)
 */
#include <cosim_trajectory.h>

#include <stdio.h>

int main(void)
{
    static const char *const names[7] = {"displacement", "velocity", "acceleration", "jerk",
                                         "snap",         "crackle",  "pop"};
    ctraj_profile profile;
    ctraj_options options;
    char msg[CTRAJ_MSG_LEN];
    double peaks[7], mid[7], end[7];
    int rc, r;
    if (ctraj_abi_version() != CTRAJ_ABI_VERSION) {
        fprintf(stderr, "library ABI %d, header ABI %d\n", ctraj_abi_version(),
                CTRAJ_ABI_VERSION);
        return 2;
    }
    ctraj_options_default(&options);
    options.period = 1.0; /* P fixed: the paper's base parametrisation */
    rc = ctraj_plan(&profile, 64.0, NULL, &options, msg, sizeof msg);
    if (rc != CTRAJ_OK) {
        fprintf(stderr, "%s: %s\n", ctraj_status_name(rc), msg);
        return 1;
    }
    printf("cosim-trajectory %s (ABI %d)\n", ctraj_version(), ctraj_abi_version());
    printf("period %.17g gain %.17g widths %.17g %.17g %.17g %.17g duration %.17g\n",
           profile.period, profile.gain, profile.widths[0], profile.widths[1],
           profile.widths[2], profile.widths[3], profile.duration);
    ctraj_peaks(&profile, peaks);
    for (r = 6; r >= 0; r--) { /* Figure 2's order: pop first */
        printf("peak %s %.17g\n", names[r], peaks[r]);
    }
    ctraj_evaluate(&profile, 0.5 * profile.duration, mid); /* the cruise: peak velocity */
    ctraj_evaluate(&profile, profile.duration, end);       /* at rest at 64 */
    printf("at %.17g s: position %.17g velocity %.17g\n", 0.5 * profile.duration, mid[0],
           mid[1]);
    printf("at %.17g s: position %.17g velocity %.17g\n", profile.duration, end[0], end[1]);
    return 0;
}
