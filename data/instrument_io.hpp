#pragma once
// One HDF5 group per instrument, the same for a measured test (flume import) and an emulated one
// (flume run, flume replay): /instruments/<id>/ with the time, the values, the unit, the
// declaration it was built from and, for emulated instruments, the ground truth. The layout is
// documented in data/FORMAT.md.
#include <string>
#include <vector>

#include "data/h5.hpp"
#include "sensors/instruments.hpp"
#include "sensors/record.hpp"

namespace flume {

// shared_time: the path of an existing time_s dataset to link instead of writing r.time_s again.
void write_instrument(const h5::Group& instruments, const InstrumentRecord& r, const std::string& shared_time = "");
// /instruments as a whole: the logger's rate and release time as attributes, then one group per
// record. Records on the same clock as an earlier one share its time_s (an HDF5 hard link).
void write_instruments(h5::Group& parent, const LoggerDecl& logger, const std::vector<InstrumentRecord>& records);
InstrumentRecord read_instrument(const h5::Group& instruments, const std::string& id);
std::vector<InstrumentRecord> read_instruments(const h5::Group& instruments);

}  // namespace flume
