// Large allocations are advised onto transparent huge pages (sim/huge_pages.cpp); the kernel
// says in /proc/self/smaps which mappings it may back with them.
#include <catch2/catch.hpp>

#include <cstdint>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace {

// The "THPeligible" flag of the mapping that holds address p (-1 when there is none).
int huge_page_eligible(const void* p) {
  const std::uintptr_t a = reinterpret_cast<std::uintptr_t>(p);
  std::ifstream smaps("/proc/self/smaps");
  bool inside = false;
  for (std::string line; std::getline(smaps, line);) {
    std::uintptr_t lo = 0, hi = 0;
    char dash = 0;
    std::istringstream head(line);
    if (head >> std::hex >> lo >> dash >> hi && dash == '-') inside = lo <= a && a < hi;  // a mapping's first line
    if (inside && line.rfind("THPeligible:", 0) == 0) return std::stoi(line.substr(12));
  }
  return -1;
}

}  // namespace

TEST_CASE("arrays of 2 MiB or more lie on memory advised for huge pages", "[memory]") {
  std::ifstream enabled("/sys/kernel/mm/transparent_hugepage/enabled");
  std::string mode;
  std::getline(enabled, mode);
  INFO("transparent huge pages: " << mode);
  if (mode.empty() || mode.find("[never]") != std::string::npos) {
    WARN("this kernel has transparent huge pages off: nothing to check");
    return;
  }
  const std::vector<double> small(1000, 1.0);
  const std::vector<double> large(std::size_t(16) << 20, 1.0);  // 128 MiB, as a bed of 300,000 grains holds
  CHECK(huge_page_eligible(large.data() + large.size() / 2) == 1);
  // Only what is advised: with THP on request (madvise), a small array's memory is not eligible.
  if (mode.find("[madvise]") != std::string::npos) CHECK(huge_page_eligible(small.data()) == 0);
}
