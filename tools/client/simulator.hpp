// A simulated AR session with known truth: a poster on a table, a 400-frame camera
// trajectory in the paper's three phases, a noisy point cloud with outliers, a drifting view
// matrix and noisy server corners; the geometry adapter's size and pose errors (Table 3).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace jaguar::client {

struct SimulationOptions {
  double poster_width_m = 0.125, poster_height_m = 0.185;  ///< the paper's poster
  int frames = 400;                                        ///< split into three equal phases
  int sessions = 20;                                       ///< independent sessions averaged
  double corner_noise_px = 1.0;   ///< Gaussian noise of the server's corners (480x640 frame)
  double cloud_noise_m = 0.005;   ///< Gaussian noise of the point cloud
  double outlier_fraction = 0.1;  ///< cloud points anywhere in a 2 m box
  int cloud_points = 300;
  /// Per-frame random walk of the tracking error in V: translation (m) and rotation (deg).
  double drift_m = 0.0003, drift_deg = 0.02;
  uint64_t seed = 1;
  void check() const;
};

struct PhaseError {
  std::string phase;
  double translation_cm_mean = 0, translation_cm_std = 0;
  double rotation_deg_mean = 0, rotation_deg_std = 0;
};

struct SimulationReport {
  double size_error_pct = 0;       ///< mean over sessions of the width and height errors
  int sessions = 0, rejected = 0;  ///< sessions whose first frame gave no pose
  std::vector<PhaseError> phases;  ///< rotate, left-right, forward-backward
};

SimulationReport simulate(const SimulationOptions& options);

}  // namespace jaguar::client
