#include "data/h5.hpp"

#include <libdeflate.h>

#include <algorithm>
#include <cstring>
#include <exception>
#include <memory>
#include <type_traits>

namespace flume::h5 {
namespace {

// Silence HDF5's own error printing; we report with file and object names instead.
struct Quiet {
  Quiet() { H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr); }
} quiet;

// libdeflate's level 1: twice zlib's speed and a better ratio (BENCHMARKS.md); its zlib-wrapped
// output is what HDF5's deflate filter reads.
constexpr int kDeflateLevel = 1;
constexpr hsize_t kChunkElements = 65536;         // elements per chunk of a numeric array
constexpr hsize_t kByteChunk = hsize_t(1) << 20;  // bytes per chunk of a verbatim file
constexpr hsize_t kCompressFrom = 4096;           // numeric arrays below this many elements stay contiguous
constexpr std::size_t kBatchChunks = 64;          // chunks compressed at once between writes (bounds memory)

// One chunk as HDF5's filters store it: padded to the full chunk (edge chunks are stored whole),
// byte-shuffled when asked (H5Z shuffle: byte j of every element, then byte j + 1, ...), deflated.
// The scratch buffers are per thread and kept, so a chunk costs no allocation but its result.
std::vector<unsigned char> compress_chunk(const unsigned char* data, std::size_t bytes, std::size_t chunk_bytes,
                                          std::size_t element_bytes, bool shuffle) {
  thread_local std::vector<unsigned char> plain, packed;
  const unsigned char* src = data;
  if (shuffle || bytes < chunk_bytes) {
    plain.assign(chunk_bytes, 0);
    if (shuffle) {
      const std::size_t n = chunk_bytes / element_bytes, used = bytes / element_bytes;
      for (std::size_t i = 0; i < used; ++i)
        for (std::size_t j = 0; j < element_bytes; ++j) plain[j * n + i] = data[i * element_bytes + j];
    } else {
      std::memcpy(plain.data(), data, bytes);
    }
    src = plain.data();
  }
  thread_local std::unique_ptr<libdeflate_compressor, void (*)(libdeflate_compressor*)> z(
      libdeflate_alloc_compressor(kDeflateLevel), libdeflate_free_compressor);
  if (!z) throw H5Error("libdeflate cannot start a compressor");
  const std::size_t bound = libdeflate_zlib_compress_bound(z.get(), chunk_bytes);
  if (packed.size() < bound) packed.resize(bound);
  const std::size_t size = libdeflate_zlib_compress(z.get(), src, chunk_bytes, packed.data(), packed.size());
  if (size == 0) throw H5Error("libdeflate cannot compress a chunk");
  return std::vector<unsigned char>(packed.begin(), packed.begin() + std::ptrdiff_t(size));
}

}  // namespace

// Writes an array chunked along dims[0] (chunk_rows per chunk), compressed in parallel.
static void write_chunked(const Group& g, const std::string& name, hid_t type, const void* data,
                          const std::vector<hsize_t>& dims, hsize_t chunk_rows, const std::string& file) {
  const std::size_t element = H5Tget_size(type);
  std::size_t row_bytes = element;
  for (std::size_t d = 1; d < dims.size(); ++d) row_bytes *= dims[d];
  const std::size_t chunk_bytes = chunk_rows * row_bytes, total = dims[0] * row_bytes;
  const std::size_t chunks = (dims[0] + chunk_rows - 1) / chunk_rows;
  const auto* bytes = static_cast<const unsigned char*>(data);
  auto chunk = [&](std::size_t c, bool shuffle) {
    const std::size_t from = c * chunk_bytes;
    return compress_chunk(bytes + from, std::min(chunk_bytes, total - from), chunk_bytes, element, shuffle);
  };
  std::vector<unsigned char> first = chunk(0, false);
  bool shuffle = false;
  if (element > 1) {
    std::vector<unsigned char> shuffled = chunk(0, true);
    if (shuffled.size() < first.size()) first.swap(shuffled), shuffle = true;
  }
  Handle props(H5Pcreate(H5P_DATASET_CREATE), H5Pclose);
  std::vector<hsize_t> chunk_dims(dims);
  chunk_dims[0] = chunk_rows;
  H5Pset_chunk(props.id(), int(chunk_dims.size()), chunk_dims.data());
  if (shuffle) H5Pset_shuffle(props.id());
  H5Pset_deflate(props.id(), kDeflateLevel);
  Handle space(H5Screate_simple(int(dims.size()), dims.data(), nullptr), H5Sclose);
  Handle ds(H5Dcreate2(g.id(), name.c_str(), type, space.id(), H5P_DEFAULT, props.id(), H5P_DEFAULT), H5Dclose);
  if (ds.id() < 0) throw H5Error(file + ": cannot create " + g.path() + "/" + name);
  std::vector<hsize_t> offset(dims.size(), 0);
  auto store = [&](std::size_t c, const std::vector<unsigned char>& z) {
    offset[0] = c * chunk_rows;
    if (H5Dwrite_chunk(ds.id(), H5P_DEFAULT, 0, offset.data(), z.size(), z.data()) < 0)
      throw H5Error(file + ": cannot write " + g.path() + "/" + name);
  };
  store(0, first);
  std::vector<std::vector<unsigned char>> batch(kBatchChunks);
  for (std::size_t c0 = 1; c0 < chunks; c0 += kBatchChunks) {
    const std::size_t n = std::min(kBatchChunks, chunks - c0);
    std::exception_ptr error;
#pragma omp parallel for schedule(dynamic)
    for (std::size_t k = 0; k < n; ++k) {
      try {
        batch[k] = chunk(c0 + k, shuffle);
      } catch (...) {
#pragma omp critical
        error = std::current_exception();
      }
    }
    if (error) std::rethrow_exception(error);
    for (std::size_t k = 0; k < n; ++k) store(c0 + k, batch[k]);  // HDF5 itself runs on one thread
  }
}

void Group::fail(const std::string& what) const {
  throw H5Error(file_ + ": " + what + " (in " + path_ + ")");
}

Group Group::group(const std::string& name) const {
  if (has(name)) return open_group(name);
  // Links and attributes keep their creation order, so a group reads back in the order it was written.
  Handle props(H5Pcreate(H5P_GROUP_CREATE), H5Pclose);
  H5Pset_link_creation_order(props.id(), H5P_CRT_ORDER_TRACKED | H5P_CRT_ORDER_INDEXED);
  H5Pset_attr_creation_order(props.id(), H5P_CRT_ORDER_TRACKED | H5P_CRT_ORDER_INDEXED);
  hid_t g = H5Gcreate2(id(), name.c_str(), H5P_DEFAULT, props.id(), H5P_DEFAULT);
  if (g < 0) fail("cannot create group " + name);
  return Group(Handle(g, H5Gclose), path_ + "/" + name, file_);
}

Group Group::open_group(const std::string& name) const {
  hid_t g = H5Gopen2(id(), name.c_str(), H5P_DEFAULT);
  if (g < 0) fail("missing group " + name);
  return Group(Handle(g, H5Gclose), path_ + "/" + name, file_);
}

bool Group::has(const std::string& name) const { return H5Lexists(id(), name.c_str(), H5P_DEFAULT) > 0; }

bool Group::is_group(const std::string& name) const {
  if (!has(name)) return false;
  Handle o(H5Oopen(id(), name.c_str(), H5P_DEFAULT), H5Oclose);
  return o.id() >= 0 && H5Iget_type(o.id()) == H5I_GROUP;
}

bool Group::has_attr(const std::string& name) const { return H5Aexists(id(), name.c_str()) > 0; }

void Group::remove(const std::string& name) const {
  if (H5Ldelete(id(), name.c_str(), H5P_DEFAULT) < 0) fail("cannot delete " + name);
}

// Creation order where the group tracks it (every group made by group()), else name order.
static H5_index_t order_of(hid_t group, bool links) {
  Handle props(H5Gget_create_plist(group), H5Pclose);
  unsigned flags = 0;
  if (links) H5Pget_link_creation_order(props.id(), &flags);
  else H5Pget_attr_creation_order(props.id(), &flags);
  return flags & H5P_CRT_ORDER_INDEXED ? H5_INDEX_CRT_ORDER : H5_INDEX_NAME;
}

std::vector<std::string> Group::children() const {
  std::vector<std::string> out;
  H5Literate(
      id(), order_of(id(), true), H5_ITER_INC, nullptr,
      [](hid_t, const char* name, const H5L_info_t*, void* data) -> herr_t {
        static_cast<std::vector<std::string>*>(data)->push_back(name);
        return 0;
      },
      &out);
  return out;
}

std::vector<std::string> Group::attr_names() const {
  std::vector<std::string> out;
  H5Aiterate2(
      id(), order_of(id(), false), H5_ITER_INC, nullptr,
      [](hid_t, const char* name, const H5A_info_t*, void* data) -> herr_t {
        static_cast<std::vector<std::string>*>(data)->push_back(name);
        return 0;
      },
      &out);
  return out;
}

template <class T>
static void write_array(const Group& g, const std::string& name, hid_t type, const T* data,
                        std::vector<hsize_t> dims, const std::string& file) {
  if (g.has(name)) g.remove(name);
  hsize_t total = 1;
  for (auto d : dims) total *= d;
  if (total >= kCompressFrom) {
    const hsize_t row = total / dims[0];
    return write_chunked(g, name, type, data, dims, std::min<hsize_t>(dims[0], std::max<hsize_t>(1, kChunkElements / row)), file);
  }
  Handle space(H5Screate_simple(int(dims.size()), dims.data(), nullptr), H5Sclose);
  Handle ds(H5Dcreate2(g.id(), name.c_str(), type, space.id(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Dclose);
  if (ds.id() < 0 || (total > 0 && H5Dwrite(ds.id(), type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data) < 0))
    throw H5Error(file + ": cannot write " + g.path() + "/" + name);
}

void Group::write(const std::string& name, const std::vector<double>& v) const {
  write_array(*this, name, H5T_NATIVE_DOUBLE, v.data(), {v.size()}, file_);
}
void Group::write(const std::string& name, const std::vector<Vec3>& v) const {
  write_array(*this, name, H5T_NATIVE_DOUBLE, v.empty() ? nullptr : v[0].data(), {v.size(), 3}, file_);
}
void Group::write(const std::string& name, const std::vector<std::int64_t>& v) const {
  write_array(*this, name, H5T_NATIVE_INT64, v.data(), {v.size()}, file_);
}
void Group::write(const std::string& name, const std::vector<std::uint32_t>& v) const {
  write_array(*this, name, H5T_NATIVE_UINT32, v.data(), {v.size()}, file_);
}
void Group::write_table(const std::string& name, const std::vector<double>& v, std::size_t columns) const {
  if (columns == 0 || v.size() % columns) fail("a table of " + std::to_string(v.size()) + " values for " + name);
  write_array(*this, name, H5T_NATIVE_DOUBLE, v.data(), {v.size() / columns, columns}, file_);
}

void Group::write_bytes(const std::string& name, std::string_view bytes) const {
  if (has(name)) remove(name);
  if (bytes.empty()) return write_array(*this, name, H5T_NATIVE_UINT8, bytes.data(), {0}, file_);
  write_chunked(*this, name, H5T_NATIVE_UINT8, bytes.data(), {bytes.size()}, std::min<hsize_t>(bytes.size(), kByteChunk),
                file_);
}

void Group::write(const std::string& name, const std::vector<std::uint8_t>& v, const std::vector<hsize_t>& dims) const {
  hsize_t total = 1;
  for (auto d : dims) total *= d;
  if (dims.empty() || total != v.size()) fail("the shape given for " + name + " does not hold its " + std::to_string(v.size()) + " bytes");
  if (has(name)) remove(name);
  if (total == 0) return write_array(*this, name, H5T_NATIVE_UINT8, v.data(), dims, file_);
  write_chunked(*this, name, H5T_NATIVE_UINT8, v.data(), dims, 1, file_);
}

void Group::link(const std::string& name, const std::string& target_path) const {
  if (has(name)) remove(name);
  if (H5Lcreate_hard(id(), target_path.c_str(), id(), name.c_str(), H5P_DEFAULT, H5P_DEFAULT) < 0)
    fail("cannot link " + name + " to " + target_path);
}

static Handle string_type(std::size_t size) {
  Handle t(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(t.id(), std::max<std::size_t>(1, size));
  H5Tset_cset(t.id(), H5T_CSET_UTF8);
  return t;
}

void Group::write_text(const std::string& name, const std::string& text) const {
  if (has(name)) remove(name);
  Handle type = string_type(text.size());
  Handle space(H5Screate(H5S_SCALAR), H5Sclose);
  Handle ds(H5Dcreate2(id(), name.c_str(), type.id(), space.id(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Dclose);
  std::string padded = text.empty() ? std::string(1, '\0') : text;
  if (ds.id() < 0 || H5Dwrite(ds.id(), type.id(), H5S_ALL, H5S_ALL, H5P_DEFAULT, padded.data()) < 0)
    fail("cannot write " + name);
}

// The whole dataset, read as `type` into a container (a vector or a string) of values of
// `per_t` elements each; its shape in `dims`.
template <class C>
static C read_array(const Group& g, const std::string& name, hid_t type, std::size_t per_t, std::vector<hsize_t>& dims,
                    const std::string& file) {
  Handle ds(H5Dopen2(g.id(), name.c_str(), H5P_DEFAULT), H5Dclose);
  if (ds.id() < 0) throw H5Error(file + ": missing dataset " + g.path() + "/" + name);
  Handle space(H5Dget_space(ds.id()), H5Sclose);
  const int rank = H5Sget_simple_extent_ndims(space.id());
  if (rank < 1) throw H5Error(file + ": " + g.path() + "/" + name + " is not an array");
  dims.assign(std::size_t(rank), 0);
  H5Sget_simple_extent_dims(space.id(), dims.data(), nullptr);
  hsize_t total = 1;
  for (auto d : dims) total *= d;
  C out;
  out.resize(total / per_t);
  if (total > 0 && H5Dread(ds.id(), type, H5S_ALL, H5S_ALL, H5P_DEFAULT, out.data()) < 0)
    throw H5Error(file + ": cannot read " + g.path() + "/" + name);
  return out;
}

// A (n) or (n x width) array, as its shape must be.
template <class T>
static std::vector<T> read_shaped(const Group& g, const std::string& name, hid_t type, std::size_t width,
                                  const std::string& file) {
  std::vector<hsize_t> dims;
  auto out = read_array<std::vector<T>>(g, name, type, std::is_same_v<T, Vec3> ? 3 : 1, dims, file);
  const bool ok = width == 1 ? dims.size() == 1 : dims.size() == 2 && dims[1] == width;
  if (!ok) throw H5Error(file + ": " + g.path() + "/" + name + " has an unexpected shape");
  return out;
}

std::vector<double> Group::read_doubles(const std::string& name) const {
  return read_shaped<double>(*this, name, H5T_NATIVE_DOUBLE, 1, file_);
}
std::vector<Vec3> Group::read_vec3(const std::string& name) const {
  return read_shaped<Vec3>(*this, name, H5T_NATIVE_DOUBLE, 3, file_);
}
std::vector<std::int64_t> Group::read_int64(const std::string& name) const {
  return read_shaped<std::int64_t>(*this, name, H5T_NATIVE_INT64, 1, file_);
}
std::vector<std::uint32_t> Group::read_uint32(const std::string& name) const {
  return read_shaped<std::uint32_t>(*this, name, H5T_NATIVE_UINT32, 1, file_);
}
std::vector<double> Group::read_table(const std::string& name, std::size_t columns) const {
  return read_shaped<double>(*this, name, H5T_NATIVE_DOUBLE, columns, file_);
}
std::string Group::read_bytes(const std::string& name) const {
  std::vector<hsize_t> dims;
  std::string out = read_array<std::string>(*this, name, H5T_NATIVE_UINT8, 1, dims, file_);
  if (dims.size() != 1) fail(name + " is not a 1-d byte array");
  return out;
}
std::vector<std::uint8_t> Group::read_uint8(const std::string& name, std::vector<hsize_t>& dims) const {
  return read_array<std::vector<std::uint8_t>>(*this, name, H5T_NATIVE_UINT8, 1, dims, file_);
}

std::string Group::read_text(const std::string& name) const {
  Handle ds(H5Dopen2(id(), name.c_str(), H5P_DEFAULT), H5Dclose);
  if (ds.id() < 0) fail("missing dataset " + name);
  Handle type(H5Dget_type(ds.id()), H5Tclose);
  std::string out(H5Tget_size(type.id()), '\0');
  Handle mem = string_type(out.size());
  if (H5Dread(ds.id(), mem.id(), H5S_ALL, H5S_ALL, H5P_DEFAULT, out.data()) < 0) fail("cannot read " + name);
  out.resize(std::strlen(out.c_str()));
  return out;
}

static void write_attr(const Group& g, const std::string& name, hid_t type, const void* data) {
  if (H5Aexists(g.id(), name.c_str()) > 0) H5Adelete(g.id(), name.c_str());
  Handle space(H5Screate(H5S_SCALAR), H5Sclose);
  Handle a(H5Acreate2(g.id(), name.c_str(), type, space.id(), H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  if (a.id() < 0 || H5Awrite(a.id(), type, data) < 0) throw H5Error("cannot write attribute " + g.path() + "@" + name);
}

void Group::attr(const std::string& name, double v) const { write_attr(*this, name, H5T_NATIVE_DOUBLE, &v); }
void Group::attr(const std::string& name, std::int64_t v) const { write_attr(*this, name, H5T_NATIVE_INT64, &v); }
void Group::attr(const std::string& name, const std::string& v) const {
  Handle type = string_type(v.size());
  std::string padded = v.empty() ? std::string(1, '\0') : v;
  write_attr(*this, name, type.id(), padded.data());
}

static Handle open_attr(const Group& g, const std::string& name, const std::string& file) {
  Handle a(H5Aopen(g.id(), name.c_str(), H5P_DEFAULT), H5Aclose);
  if (a.id() < 0) throw H5Error(file + ": missing attribute " + g.path() + "@" + name);
  return a;
}
double Group::attr_double(const std::string& name) const {
  double v = 0;
  H5Aread(open_attr(*this, name, file_).id(), H5T_NATIVE_DOUBLE, &v);
  return v;
}
std::int64_t Group::attr_int(const std::string& name) const {
  std::int64_t v = 0;
  H5Aread(open_attr(*this, name, file_).id(), H5T_NATIVE_INT64, &v);
  return v;
}
std::string Group::attr_text(const std::string& name) const {
  Handle a = open_attr(*this, name, file_);
  Handle type(H5Aget_type(a.id()), H5Tclose);
  std::string out(H5Tget_size(type.id()), '\0');
  Handle mem = string_type(out.size());
  H5Aread(a.id(), mem.id(), out.data());
  out.resize(std::strlen(out.c_str()));
  return out;
}

File File::create(const std::string& path) {
  File f;
  hid_t id = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  if (id < 0) throw H5Error(path + ": cannot create the HDF5 file");
  f.h_ = Handle(id, H5Fclose);
  f.path_ = path;
  f.root_ = Group(Handle(H5Gopen2(id, "/", H5P_DEFAULT), H5Gclose), "", path);
  return f;
}

File File::open(const std::string& path, bool writable) {
  File f;
  hid_t id = H5Fopen(path.c_str(), writable ? H5F_ACC_RDWR : H5F_ACC_RDONLY, H5P_DEFAULT);
  if (id < 0) throw H5Error(path + ": cannot open as an HDF5 file (missing or damaged)");
  f.h_ = Handle(id, H5Fclose);
  f.path_ = path;
  f.root_ = Group(Handle(H5Gopen2(id, "/", H5P_DEFAULT), H5Gclose), "", path);
  return f;
}

void File::flush() const { H5Fflush(h_.id(), H5F_SCOPE_GLOBAL); }
void File::close() {
  root_ = Group();
  h_.reset();
}

}  // namespace flume::h5
