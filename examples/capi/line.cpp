// A synchronised straight-line move of x, y, z and yaw from C++ (the C library's header is
// C++-ready): per-axis limits, a path speed limit on x-y-z, P = 0.05 s; sampled at 10 Hz.
//
//   c++ line.cpp $(pkg-config --cflags --libs cosim-trajectory) -o line && ./line
#include <cosim_trajectory.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>

namespace {

// plan or throw, with the library's one-line message
ctraj_line plan_line(const std::array<double, 4> &start, const std::array<double, 4> &end)
{
    std::array<ctraj_limits, 4> axis{};
    for (auto &lim : axis) {
        ctraj_limits_unbounded(&lim);
        lim.velocity = 2.0;     // m/s (rad/s for yaw)
        lim.acceleration = 3.0; // m/s^2
        lim.jerk = 10.0;        // m/s^3
    }
    ctraj_limits path;
    ctraj_limits_unbounded(&path);
    path.velocity = 1.5; // the speed along the x-y-z path
    ctraj_options options;
    ctraj_options_default(&options);
    options.period = 0.05;
    ctraj_line line;
    char msg[CTRAJ_MSG_LEN];
    int rc = ctraj_plan_line(&line, 4, start.data(), end.data(), axis.data(), &path,
                             0x7u /* x, y, z */, &options, msg, sizeof msg);
    if (rc != CTRAJ_OK) {
        throw std::runtime_error(std::string(ctraj_status_name(rc)) + ": " + msg);
    }
    return line;
}

} // namespace

int main()
{
    const ctraj_line line = plan_line({0.0, 0.0, 0.0, 0.0}, {3.0, -2.0, 1.0, M_PI / 2});
    std::printf("duration %.6f s\n", line.profile.duration);
    std::array<double, 7 * 4> out{};
    for (double t = 0.0; t <= line.profile.duration + 1e-9; t += 0.1) {
        ctraj_line_evaluate(&line, t, out.data());
        std::printf("%5.2f  x %8.5f  y %8.5f  z %8.5f  yaw %8.5f  |v| %8.5f\n", t, out[0],
                    out[7], out[14], out[21],
                    std::sqrt(out[1] * out[1] + out[8] * out[8] + out[15] * out[15]));
    }
    return 0;
}
