#include "data/h5.hpp"

#include <cstring>

namespace flume::h5 {
namespace {

// Silence HDF5's own error printing; we report with file and object names instead.
struct Quiet {
  Quiet() { H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr); }
} quiet;

// Chunked and compressed for arrays large enough to gain from it.
Handle create_props(const std::vector<hsize_t>& dims) {
  Handle p(H5Pcreate(H5P_DATASET_CREATE), H5Pclose);
  hsize_t total = 1;
  for (auto d : dims) total *= d;
  if (total >= 4096) {
    std::vector<hsize_t> chunk(dims);
    chunk[0] = std::min<hsize_t>(dims[0], std::max<hsize_t>(1, 65536 / std::max<hsize_t>(1, total / dims[0])));
    H5Pset_chunk(p.id(), int(chunk.size()), chunk.data());
    H5Pset_shuffle(p.id());
    H5Pset_deflate(p.id(), 4);
  }
  return p;
}

}  // namespace

void Group::fail(const std::string& what) const {
  throw H5Error(file_ + ": " + what + " (in " + path_ + ")");
}

Group Group::group(const std::string& name) const {
  if (has(name)) return open_group(name);
  hid_t g = H5Gcreate2(id(), name.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  if (g < 0) fail("cannot create group " + name);
  return Group(Handle(g, H5Gclose), path_ + "/" + name, file_);
}

Group Group::open_group(const std::string& name) const {
  hid_t g = H5Gopen2(id(), name.c_str(), H5P_DEFAULT);
  if (g < 0) fail("missing group " + name);
  return Group(Handle(g, H5Gclose), path_ + "/" + name, file_);
}

bool Group::has(const std::string& name) const { return H5Lexists(id(), name.c_str(), H5P_DEFAULT) > 0; }

void Group::remove(const std::string& name) const {
  if (H5Ldelete(id(), name.c_str(), H5P_DEFAULT) < 0) fail("cannot delete " + name);
}

std::vector<std::string> Group::children() const {
  std::vector<std::string> out;
  H5Literate(
      id(), H5_INDEX_NAME, H5_ITER_INC, nullptr,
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
      id(), H5_INDEX_NAME, H5_ITER_INC, nullptr,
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
  Handle space(H5Screate_simple(int(dims.size()), dims.data(), nullptr), H5Sclose);
  Handle props = dims[0] > 0 ? create_props(dims) : Handle(H5Pcreate(H5P_DATASET_CREATE), H5Pclose);
  Handle ds(H5Dcreate2(g.id(), name.c_str(), type, space.id(), H5P_DEFAULT, props.id(), H5P_DEFAULT), H5Dclose);
  if (ds.id() < 0 || (dims[0] > 0 && H5Dwrite(ds.id(), type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data) < 0))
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

template <class T>
static std::vector<T> read_array(const Group& g, const std::string& name, hid_t type, std::size_t width,
                                 const std::string& file) {
  Handle ds(H5Dopen2(g.id(), name.c_str(), H5P_DEFAULT), H5Dclose);
  if (ds.id() < 0) throw H5Error(file + ": missing dataset " + g.path() + "/" + name);
  Handle space(H5Dget_space(ds.id()), H5Sclose);
  hsize_t dims[2] = {0, 0};
  int rank = H5Sget_simple_extent_dims(space.id(), dims, nullptr);
  if (rank < 1 || (width > 1 && (rank != 2 || dims[1] != width)))
    throw H5Error(file + ": " + g.path() + "/" + name + " has an unexpected shape");
  std::vector<T> out(dims[0]);
  if (dims[0] > 0 && H5Dread(ds.id(), type, H5S_ALL, H5S_ALL, H5P_DEFAULT, out.data()) < 0)
    throw H5Error(file + ": cannot read " + g.path() + "/" + name);
  return out;
}

std::vector<double> Group::read_doubles(const std::string& name) const {
  return read_array<double>(*this, name, H5T_NATIVE_DOUBLE, 1, file_);
}
std::vector<Vec3> Group::read_vec3(const std::string& name) const {
  return read_array<Vec3>(*this, name, H5T_NATIVE_DOUBLE, 3, file_);
}
std::vector<std::int64_t> Group::read_int64(const std::string& name) const {
  return read_array<std::int64_t>(*this, name, H5T_NATIVE_INT64, 1, file_);
}
std::vector<std::uint32_t> Group::read_uint32(const std::string& name) const {
  return read_array<std::uint32_t>(*this, name, H5T_NATIVE_UINT32, 1, file_);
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
