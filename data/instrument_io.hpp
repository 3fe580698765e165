#pragma once
// One HDF5 group per instrument, the same for a measured test (flume import) and an emulated one
// (flume run, flume replay): /instruments/<id>/ with the time, the values, the unit, the
// declaration it was built from and, for emulated instruments, the ground truth. The layout is
// documented in data/FORMAT.md.
#include <string>
#include <vector>

#include "data/h5.hpp"
#include "sensors/record.hpp"

namespace flume {

void write_instrument(const h5::Group& instruments, const InstrumentRecord& r);
InstrumentRecord read_instrument(const h5::Group& instruments, const std::string& id);
std::vector<InstrumentRecord> read_instruments(const h5::Group& instruments);

}  // namespace flume
