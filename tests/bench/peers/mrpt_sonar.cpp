// MRPT's sonar-cone insertion on the benchmark's readings (`make bench-peers`).
//
// Usage: mrpt_sonar READINGS.f64 RESOLUTION_M APERTURE_RAD MIN_RANGE_M MAX_RANGE_M
//                   X_MIN X_MAX Y_MIN Y_MAX REPEATS
// READINGS.f64 holds, per reading, four little-endian float64s: the transducer's
// world x, y (m), its axis yaw (rad) and the range (m), as tests/bench/peers/workload.py
// writes them.  Each reading is one mrpt::obs::CObservationRange with one
// measurement inserted into an mrpt::maps::COccupancyGridMap2D (MRPT 2.5.x, Debian's
// libmrpt-maps-dev), the API of COccupancyGridMap2D.h, CObservationRange.h and
// CMetricMap::insertObservation.  Two facts of MRPT's insertion
// (COccupancyGridMap2D_insert.cpp, the CObservationRange branch) shape the harness:
//   - every measurement of one observation is drawn from the first measurement's
//     pose, so each reading is its own observation;
//   - the cone spans [yaw - aperture, yaw], not yaw +- aperture/2, so the sensor is
//     given yaw + aperture/2 to centre it on the reading's axis.
// The grid is made with the room's bounds plus the beams' reach beforehand, so no
// insertion resizes it (MRPT grows a grid whose beams come within 15 cells of an edge).
// maxDistanceInsertion is a hair above the maximum range, so every reading (all are
// echoes, clipped to [min, max]) is inserted as an echo like sonarmap's.
// Prints one line of JSON: readings, the fastest repeat's CPU and wall seconds, the cells changed.
#include <mrpt/maps/COccupancyGridMap2D.h>
#include <mrpt/obs/CObservationRange.h>
#include <mrpt/poses/CPose3D.h>

#include <algorithm>
#include <chrono>
#include <ctime>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <limits>
#include <vector>

int main(int argc, char** argv)
{
	if (argc != 11)
	{
		std::cerr << "usage: " << argv[0]
				  << " READINGS.f64 RESOLUTION_M APERTURE_RAD MIN_RANGE_M MAX_RANGE_M"
					 " X_MIN X_MAX Y_MIN Y_MAX REPEATS\n";
		return 2;
	}
	std::ifstream in(argv[1], std::ios::binary | std::ios::ate);
	const auto bytes = in ? static_cast<size_t>(in.tellg()) : 0;
	if (bytes == 0 || bytes % (4 * sizeof(double)) != 0)
	{
		std::cerr << argv[1] << ": expected a whole number of 4-float64 readings, got "
				  << bytes << " bytes\n";
		return 2;
	}
	std::vector<double> values(bytes / sizeof(double));
	in.seekg(0);
	in.read(reinterpret_cast<char*>(values.data()), static_cast<std::streamsize>(bytes));
	const size_t readings = values.size() / 4;

	const float resolution = std::strtof(argv[2], nullptr);
	const float aperture = std::strtof(argv[3], nullptr);
	const float min_range = std::strtof(argv[4], nullptr);
	const float max_range = std::strtof(argv[5], nullptr);
	const float x_min = std::strtof(argv[6], nullptr), x_max = std::strtof(argv[7], nullptr);
	const float y_min = std::strtof(argv[8], nullptr), y_max = std::strtof(argv[9], nullptr);
	const int repeats = std::atoi(argv[10]);

	mrpt::obs::CObservationRange obs;
	obs.minSensorDistance = min_range;
	obs.maxSensorDistance = max_range;
	obs.sensorConeApperture = aperture;
	obs.sensedData.resize(1);

	double best = std::numeric_limits<double>::infinity(), best_wall = best;
	size_t changed = 0;
	for (int repeat = 0; repeat < repeats; ++repeat)
	{
		mrpt::maps::COccupancyGridMap2D grid(x_min, x_max, y_min, y_max, resolution);
		grid.insertionOptions.maxDistanceInsertion = max_range + 0.01f;
		const unsigned size_x = grid.getSizeX(), size_y = grid.getSizeY();
		const auto started = std::chrono::steady_clock::now();
		const std::clock_t cpu_started = std::clock();
		for (size_t k = 0; k < readings; ++k)
		{
			const double* r = &values[4 * k];
			auto& m = obs.sensedData[0];
			m.sensorPose = mrpt::math::TPose3D(r[0], r[1], 0.0, r[2] + 0.5 * aperture, 0.0, 0.0);
			m.sensedDistance = static_cast<float>(r[3]);
			grid.insertObservation(obs);
		}
		const double cpu = double(std::clock() - cpu_started) / CLOCKS_PER_SEC;
		const std::chrono::duration<double> wall = std::chrono::steady_clock::now() - started;
		best = std::min(best, cpu);
		best_wall = std::min(best_wall, wall.count());
		if (grid.getSizeX() != size_x || grid.getSizeY() != size_y)
		{
			std::cerr << "the grid was resized during insertion: make its bounds larger\n";
			return 1;
		}
		changed = 0;
		for (unsigned y = 0; y < size_y; ++y)
			for (unsigned x = 0; x < size_x; ++x)
				changed += grid.getCell(x, y) != 0.5f;
	}
	std::printf(
		"{\"readings\": %zu, \"cpu_seconds\": %.9g, \"wall_seconds\": %.9g, \"changed_cells\": %zu}\n",
		readings, best, best_wall, changed);
	return 0;
}
