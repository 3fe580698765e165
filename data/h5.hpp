#pragma once
// A thin RAII layer over the HDF5 C API: files, groups, whole-array datasets and attributes.
// Errors throw H5Error naming the file and object.
// Large datasets are chunked along their first dimension and deflate-compressed, shuffled when
// that compresses better (decided on the first chunk: logged values, quantised by the ADC and
// printed to fixed decimals, repeat whole and compress better unshuffled; smooth series such as
// time compress better shuffled). The chunks are compressed by all OpenMP threads and stored
// with H5Dwrite_chunk; any HDF5 reader sees ordinary shuffle + deflate datasets.
#include <hdf5.h>

#include <cstdint>
#include <stdexcept>
#include <string>
#include <string_view>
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
  bool is_group(const std::string& name) const;   // false for a dataset (or nothing)
  bool has_attr(const std::string& name) const;
  void remove(const std::string& name) const;
  std::vector<std::string> children() const;
  std::vector<std::string> attr_names() const;

  void write(const std::string& name, const std::vector<double>& v) const;
  void write(const std::string& name, const std::vector<Vec3>& v) const;  // (n x 3)
  void write(const std::string& name, const std::vector<std::int64_t>& v) const;
  void write(const std::string& name, const std::vector<std::uint32_t>& v) const;
  void write_text(const std::string& name, const std::string& text) const;
  // (rows x columns) doubles, given row-major.
  void write_table(const std::string& name, const std::vector<double>& row_major, std::size_t columns) const;
  // Bytes kept verbatim: a 1-d uint8 dataset, always chunked and compressed.
  void write_bytes(const std::string& name, std::string_view bytes) const;
  // An n-d uint8 array (row-major, dims[0] x ...), one index of the first dimension per chunk
  // (one camera frame per chunk: a reader decompresses only the frames it reads).
  void write(const std::string& name, const std::vector<std::uint8_t>& v, const std::vector<hsize_t>& dims) const;
  // A second name for an existing object (an HDF5 hard link: to a reader, a dataset like any other).
  void link(const std::string& name, const std::string& target_path) const;

  std::vector<double> read_doubles(const std::string& name) const;
  std::vector<Vec3> read_vec3(const std::string& name) const;
  std::vector<std::int64_t> read_int64(const std::string& name) const;
  std::vector<std::uint32_t> read_uint32(const std::string& name) const;
  std::string read_text(const std::string& name) const;
  std::vector<double> read_table(const std::string& name, std::size_t columns) const;
  std::string read_bytes(const std::string& name) const;
  std::vector<std::uint8_t> read_uint8(const std::string& name, std::vector<hsize_t>& dims) const;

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
