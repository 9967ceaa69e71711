// Swarm-step benchmark driver for ASVLite cpp_current (header-only library).
// Lives outside the ASVLite tree; only includes its public headers.
//
// usage: swarm_bench N COMPONENTS SIM_SECONDS [options]
//   N            number of vehicles (independent Asv objects sharing one SeaSurface)
//   COMPONENTS   number of regular component waves (template parameter of
//                SeaSurface<N>; must be odd and >= 3, and one of the compiled-in list)
//   SIM_SECONDS  simulated duration; steps = round(SIM_SECONDS / 0.040)
// options:
//   --hs H         significant wave height, m (default 2.0; ASVLite derives the peak
//                  frequency from Hs via its Bretschneider/ITTC relation)
//   --heading DEG  predominant wave heading, deg clockwise from north (default 60,
//                  the pi/3 of ASVLite's own main_runtime_performance.cpp)
//   --seed S       wave random seed (default 1)
//   --spacing M    grid spacing of the vehicles, m (default 20)
//   --no-thrust    do not call get_wave_glider_thrust() before each step (zero thrust)
//   --verbose      also print a diagnostics line on stderr
//
// Prints on stdout exactly one line:
//   vehicles=N components=C steps=S wall_s=W us_per_vehicle_step=U
#include "ASVLite/asv.h"
#include <valgrind/callgrind.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <memory>
#include <string>
#include <vector>

using namespace ASVLite;

struct Options {
    long vehicles = 1;
    long components = 15;
    double sim_seconds = 60.0;
    double hs = 2.0;
    double heading_deg = 60.0;
    int seed = 1;
    double spacing = 20.0;
    bool thrust = true;
    bool verbose = false;
};

template <size_t C>
__attribute__((noinline)) void run_steps(std::vector<Asv<C>>& swarm, long steps, double hs, bool thrust,
                                         long& out_of_water) {
    const Geometry::Coordinates3D zero_pos {0.0, 0.0, 0.0};
    const Geometry::Coordinates3D zero_thrust {0.0, 0.0, 0.0};
    long oow = 0;
    for (long s = 0; s < steps; ++s) {
        for (auto& asv : swarm) {
            if (thrust) {
                auto [thrust_position, thrust_magnitude] = get_wave_glider_thrust(asv, 0.0, hs);
                asv.step_simulation(thrust_position, thrust_magnitude);
            } else {
                asv.step_simulation(zero_pos, zero_thrust);
            }
            oow += (asv.get_submersion_depth() >= 0.0);
        }
    }
    out_of_water = oow;
}

template <size_t C>
int run(const Options& o) {
    const double wave_heading = o.heading_deg * M_PI / 180.0;
    auto sea = std::make_unique<SeaSurface<C>>(o.hs, wave_heading, o.seed);

    // Wave-glider float spec, as in ASVLite's own main_runtime_performance.cpp.
    const AsvSpecification spec {.L_wl = 2.1, .B_wl = 0.6, .D = 0.25, .T = 0.15};

    std::vector<Asv<C>> swarm;
    swarm.reserve(o.vehicles);
    const long side = (long)std::ceil(std::sqrt((double)o.vehicles));
    for (long i = 0; i < o.vehicles; ++i) {
        const Geometry::Coordinates3D position {100.0 + o.spacing * (i % side), 100.0 + o.spacing * (i / side), 0.0};
        const Geometry::Coordinates3D attitude {0.0, 0.0, 0.0};
        swarm.emplace_back(spec, sea.get(), position, attitude);
    }

    const double dt = swarm.front().get_time_step_size() / 1000.0; // s (fixed 40 ms in ASVLite)
    const long steps = std::lround(o.sim_seconds / dt);
    long out_of_water = 0;

    const std::clock_t c0 = std::clock();
    const auto t0 = std::chrono::steady_clock::now();
    CALLGRIND_ZERO_STATS;
    CALLGRIND_START_INSTRUMENTATION;
    CALLGRIND_TOGGLE_COLLECT;
    run_steps<C>(swarm, steps, o.hs, o.thrust, out_of_water);
    CALLGRIND_TOGGLE_COLLECT;
    CALLGRIND_STOP_INSTRUMENTATION;
    const auto t1 = std::chrono::steady_clock::now();
    const std::clock_t c1 = std::clock();

    const double wall = std::chrono::duration<double>(t1 - t0).count();
    const double cpu = double(c1 - c0) / CLOCKS_PER_SEC;
    const double vsteps = double(steps) * double(o.vehicles);
    const double us = wall * 1e6 / vsteps;

    // Checksum over final states (keeps the work observable) and sanity checks.
    double checksum = 0.0;
    long nonfinite = 0;
    double max_abs_z = 0.0, max_abs_roll = 0.0, max_abs_pitch = 0.0, mean_speed = 0.0;
    for (const auto& asv : swarm) {
        const auto p = asv.get_position();
        const auto a = asv.get_attitude();
        const auto v = asv.get_velocity();
        const double sum = p.keys.x + p.keys.y + p.keys.z + a.keys.x + a.keys.y + a.keys.z;
        if (!std::isfinite(sum)) ++nonfinite;
        else checksum += sum;
        max_abs_z = std::max(max_abs_z, std::abs(p.keys.z));
        max_abs_roll = std::max(max_abs_roll, std::abs(a.keys.x));
        max_abs_pitch = std::max(max_abs_pitch, std::abs(a.keys.y));
        mean_speed += std::hypot(v.keys.surge, v.keys.sway) / o.vehicles;
    }

    std::printf("vehicles=%ld components=%zu steps=%ld wall_s=%.6f us_per_vehicle_step=%.4f\n", o.vehicles, C,
                steps, wall, us);
    if (o.verbose) {
        std::fprintf(stderr,
                     "# cpu_s=%.6f vehicle_steps_per_s=%.1f sim_s_per_wall_s=%.3f hs=%.2f tp_s=%.3f "
                     "thrust=%d out_of_water_frac=%.4f nonfinite=%ld max_abs_z=%.3f max_roll_deg=%.2f "
                     "max_pitch_deg=%.2f mean_speed=%.3f checksum=%.9g\n",
                     cpu, vsteps / wall, (steps * dt) / wall, o.hs, 1.0 / sea->peak_spectral_frequency,
                     (int)o.thrust, double(out_of_water) / vsteps, nonfinite, max_abs_z,
                     max_abs_roll * 180.0 / M_PI, max_abs_pitch * 180.0 / M_PI, mean_speed, checksum);
    }
    return nonfinite ? 3 : 0;
}

#define ASV_COMPONENT_LIST(X) \
    X(3) X(5) X(7) X(9) X(11) X(13) X(15) X(21) X(31) X(51) X(75) X(99) X(101) X(151) X(201) X(251) X(261) X(301)

int main(int argc, char** argv) {
    if (argc < 4) {
        std::fprintf(stderr,
                     "usage: %s N COMPONENTS SIM_SECONDS [--hs H] [--heading DEG] [--seed S] [--spacing M] "
                     "[--no-thrust] [--verbose]\ncompiled-in component counts:",
                     argv[0]);
#define PRINT_C(c) std::fprintf(stderr, " %d", c);
        ASV_COMPONENT_LIST(PRINT_C)
        std::fprintf(stderr, "\n");
        return 2;
    }
    Options o;
    o.vehicles = std::atol(argv[1]);
    o.components = std::atol(argv[2]);
    o.sim_seconds = std::atof(argv[3]);
    for (int i = 4; i < argc; ++i) {
        const std::string a = argv[i];
        auto next = [&]() -> const char* {
            if (i + 1 >= argc) { std::fprintf(stderr, "missing value for %s\n", a.c_str()); std::exit(2); }
            return argv[++i];
        };
        if (a == "--hs") o.hs = std::atof(next());
        else if (a == "--heading") o.heading_deg = std::atof(next());
        else if (a == "--seed") o.seed = std::atoi(next());
        else if (a == "--spacing") o.spacing = std::atof(next());
        else if (a == "--no-thrust") o.thrust = false;
        else if (a == "--verbose") o.verbose = true;
        else { std::fprintf(stderr, "unknown option %s\n", a.c_str()); return 2; }
    }
    if (o.vehicles < 1 || o.sim_seconds <= 0.0) { std::fprintf(stderr, "N must be >= 1 and SIM_SECONDS > 0\n"); return 2; }
    switch (o.components) {
#define CASE_C(c) case c: return run<c>(o);
        ASV_COMPONENT_LIST(CASE_C)
        default:
            std::fprintf(stderr, "component count %ld not compiled in (ASVLite needs an odd count >= 3); available:",
                         o.components);
            ASV_COMPONENT_LIST(PRINT_C)
            std::fprintf(stderr, "\n");
            return 2;
    }
}
