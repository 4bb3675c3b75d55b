// SPDX-License-Identifier: BSD-3-Clause
// kdereg_handeye: robot hand-eye calibration from files, by kernel-density weighting of residuals.
//
//   kdereg_handeye PAIRS.txt [options]                      point pairs -> T_base_camera
//   kdereg_handeye --camera CAM.pcd --robot ROBOT.pcd        point pairs by index -> T_base_camera
//   kdereg_handeye --poses POSES.txt --markers MARKERS.txt --mounting eye-to-hand|eye-in-hand
//                  --pose-format xyzrpy|xyzrpy-deg|xyzq|matrix|rvec [--euler zyx]
//   kdereg_handeye --poses POSES.txt --target-poses TARGETS.txt --mounting ...
//                  [--target-pose-format ...] [--invert-poses] [--invert-target-poses]
//
// Results: the 4×4 on stdout, a summary on stderr, --output FILE(.json|.yaml|.calib|.txt), --plot,
// --weights-pcd. Exit codes: 0 ok, 1 bad data, 2 usage error. See docs/HANDEYE.md.
//
// This file runs the tool; the command line is in handeye_options, the input files in
// handeye_input, the calibration of one method in handeye_evaluation, the stderr summary in
// handeye_summary and the output files in handeye_outputs.

#include <iostream>
#include <string>
#include <utility>
#include <vector>

#include "cli.h"
#include "handeye_evaluation.h"
#include "handeye_format.h"
#include "handeye_input.h"
#include "handeye_options.h"
#include "handeye_outputs.h"
#include "handeye_summary.h"
#include "kdereg/errors.h"
#include "kdereg/handeye.h"
#include "kdereg/handeye_target.h"
#include "output_file.h"

namespace kdereg::apps::handeye {
namespace {

int run(int argc, char** argv) {
  Options o;
  if (!parseOptions(argc, argv, o)) return 0;
  std::vector<std::string> all_outputs = o.outputs;
  if (!o.plot.empty()) all_outputs.push_back(o.plot);
  if (!o.weights_pcd.empty()) all_outputs.push_back(o.weights_pcd);
  for (std::size_t a = 0; a < all_outputs.size(); ++a) {
    for (std::size_t b = a + 1; b < all_outputs.size(); ++b) {
      if (all_outputs[a] == all_outputs[b]) throw UsageError("two outputs name " + all_outputs[a]);
    }
    checkWritable(all_outputs[a]);
  }
  Stopwatch clock;
  const Input in = o.target_mode ? readTargetPoses(o.poses, o.target_poses, o)
                   : o.pose_mode   ? readPoses(o.poses, o.markers, o)
                   : o.pairs.empty() ? readPcdPairs(o.camera_pcd, o.robot_pcd)
                                     : readPairs(o.pairs);
  std::vector<Input> tests;
  for (const auto& t : o.tests) tests.push_back(readTest(t, o));
  if (o.verbose) std::cerr << kTool << ": read inputs in " << fixed(clock.ms(), 1) << " ms\n";

  const std::string input_name = o.target_mode ? o.poses
                                 : o.pose_mode ? o.markers
                                 : o.pairs.empty() ? o.camera_pcd : o.pairs;
  Evaluated ev;
  std::vector<Evaluated> compared;
  Uncertainty u;
  try {
    clock.reset();
    ev = evaluate(o.method, o, in, tests);
    if (o.verbose) std::cerr << kTool << ": calibrated in " << fixed(clock.ms(), 1) << " ms\n";
    if (o.compare) {
      for (const char* m : {"lse", "kde", "paper"}) {
        compared.push_back(m == o.method ? ev : evaluate(m, o, in, tests));
      }
      if (o.method != "lse" && o.method != "kde" && o.method != "paper") compared.push_back(ev);
    }
    if (o.bootstrap >= 2) {
      clock.reset();
      u = o.target_mode ? bootstrapTargetPoses(in.targets, ev.params, ev.result.transform,
                                               o.bootstrap, o.seed, targetOptions(o))
                        : bootstrap(in.data, ev.params, ev.result, o.bootstrap, o.seed);
      if (o.verbose) std::cerr << kTool << ": bootstrap in " << fixed(clock.ms(), 1) << " ms\n";
    }
  } catch (const DegenerateInput& e) {
    throw DegenerateInput(input_name + ": degenerate data: " + e.what());
  } catch (const InvalidInput& e) {
    throw InvalidInput(input_name + ": " + e.what());
  }
  const Uncertainty* up = o.bootstrap >= 2 ? &u : nullptr;

  // Every output is complete in memory before any file is written.
  std::vector<std::pair<std::string, std::string>> files;
  for (const auto& out : o.outputs) {
    const std::string ext = out.substr(out.find_last_of('.'));
    if (ext == ".json") {
      files.emplace_back(out, reportJson(o, in, ev, compared, up).dump(2) + "\n");
    } else if (ext == ".txt") {
      files.emplace_back(out, formatMatrix(ev.result.transform.matrix()));
    } else {
      files.emplace_back(out, rosText(o, ev.result, out));
    }
  }
  for (const auto& [path, content] : files) writeFileAtomically(path, content);
  if (!o.plot.empty()) writePlot(o.plot, o, ev);
  if (!o.weights_pcd.empty()) writeWeightsPcd(o.weights_pcd, in, ev.result);

  std::cout << formatMatrix(ev.result.transform.matrix()) << std::flush;
  printSummary(o, in, ev, tests, up);
  if (o.compare) printCompare(o, compared);
  return 0;
}

}  // namespace
}  // namespace kdereg::apps::handeye

int main(int argc, char** argv) {
  return kdereg::apps::runTool(kdereg::apps::handeye::kTool,
                               [&] { return kdereg::apps::handeye::run(argc, argv); });
}
