#pragma once
// `flume import`: a lab export folder (../shared/lab-export/FORMAT.md) read into a TestFile.
// Every problem names the file, the line and the column. Unrecoverable ones throw ImportError
// (one message, nothing written); recoverable ones become the test's warnings. Which is which is
// listed in data/FORMAT.md ("The test file").
#include <stdexcept>
#include <string>

#include "data/test_file.hpp"

namespace flume {

class ImportError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// A channel that reads 0 V or the ADC's top code for this long without a break is stuck there.
inline constexpr double kStuckAtLimit_s = 0.010;
// Single missing samples are filled; more than this fraction of the log missing is refused
// (then logger.rate_hz, not the log, is likely wrong).
inline constexpr double kMaxMissingFraction = 0.01;

TestFile import_lab_export(const std::string& dir);

}  // namespace flume
