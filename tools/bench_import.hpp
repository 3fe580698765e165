#pragma once
// `flume bench import`: a lab export the size of a long test (EX's test.toml with four more photo
// cells: 16 channels plus the clock, 10 kHz), synthesised in a temporary folder, then imported
// and written as a test file a few times over; reports the medians.
namespace flume {

struct BenchImportOptions {
  double minutes = 10;   // of log at EX's 10 kHz
  int repeats = 3;
  bool json = false;
};

int bench_import(const BenchImportOptions& options);

}  // namespace flume
