#pragma once
// A thin RAII layer over the HDF5 C API: files, groups, whole-array datasets and attributes.
// Errors throw H5Error naming the file and object.
#include <hdf5.h>

#include <stdexcept>
#include <string>
#include <vector>

#include "sim/types.hpp"

namespace flume::h5 {

class H5Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Owns one hid_t and closes it with the right function.
class Handle {
 public:
  Handle() = default;
  Handle(hid_t id, herr_t (*close)(hid_t)) : id_(id), close_(close) {}
  Handle(Handle&& o) noexcept : id_(o.id_), close_(o.close_) { o.id_ = -1; }
  Handle& operator=(Handle&& o) noexcept {
    reset();
    id_ = o.id_, close_ = o.close_, o.id_ = -1;
    return *this;
  }
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  ~Handle() { reset(); }
  void reset() {
    if (id_ >= 0 && close_) close_(id_);
    id_ = -1;
  }
  hid_t id() const { return id_; }

 private:
  hid_t id_ = -1;
  herr_t (*close_)(hid_t) = nullptr;
};

class Group {
 public:
  Group() = default;
  Group(Handle h, std::string path, std::string file) : h_(std::move(h)), path_(std::move(path)), file_(std::move(file)) {}
  hid_t id() const { return h_.id(); }
  const std::string& path() const { return path_; }

  Group group(const std::string& name) const;        // opens, or creates when missing
  Group open_group(const std::string& name) const;   // opens; throws when missing
  bool has(const std::string& name) const;
  void remove(const std::string& name) const;
  std::vector<std::string> children() const;
  std::vector<std::string> attr_names() const;

  void write(const std::string& name, const std::vector<double>& v) const;
  void write(const std::string& name, const std::vector<Vec3>& v) const;  // (n x 3)
  void write(const std::string& name, const std::vector<std::int64_t>& v) const;
  void write(const std::string& name, const std::vector<std::uint32_t>& v) const;
  void write_text(const std::string& name, const std::string& text) const;

  std::vector<double> read_doubles(const std::string& name) const;
  std::vector<Vec3> read_vec3(const std::string& name) const;
  std::vector<std::int64_t> read_int64(const std::string& name) const;
  std::vector<std::uint32_t> read_uint32(const std::string& name) const;
  std::string read_text(const std::string& name) const;

  void attr(const std::string& name, double v) const;
  void attr(const std::string& name, std::int64_t v) const;
  void attr(const std::string& name, const std::string& v) const;
  double attr_double(const std::string& name) const;
  std::int64_t attr_int(const std::string& name) const;
  std::string attr_text(const std::string& name) const;

 private:
  [[noreturn]] void fail(const std::string& what) const;
  Handle h_;
  std::string path_, file_;
};

class File {
 public:
  static File create(const std::string& path);  // truncates
  static File open(const std::string& path, bool writable);
  Group& root() { return root_; }
  void flush() const;
  void close();
  const std::string& path() const { return path_; }

 private:
  Handle h_;
  Group root_;
  std::string path_;
};

}  // namespace flume::h5
