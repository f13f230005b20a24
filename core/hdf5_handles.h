// libhdf5 plumbing shared by the HDF5 readers and writers of rollout/
// (dataset.cpp, motion_tokens.cpp): RAII handles, C++ -> HDF5 type mapping,
// quiet error stacks turned into messages. Internal: include it from .cpp
// files only, so that <hdf5.h> stays out of public headers.
#pragma once

#include <hdf5.h>

#include <cstdint>
#include <string>
#include <utility>

namespace awm::h5 {

// Error stacks (and their auto-print setting) are per thread in thread-safe
// builds, so every entry point calls this.
inline void init_hdf5() {
  thread_local bool done = false;
  if (!done) {
    H5open();
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
    done = true;
  }
}

inline herr_t innermost_error(unsigned n, const H5E_error2_t* err, void* data) {
  if (n == 0 && err->desc) *static_cast<std::string*>(data) = err->desc;
  return 0;
}

// The most specific message on this thread's HDF5 error stack, if any.
inline std::string hdf5_detail() {
  std::string desc;
  H5Ewalk2(H5E_DEFAULT, H5E_WALK_UPWARD, innermost_error, &desc);
  H5Eclear2(H5E_DEFAULT);
  return desc.empty() ? std::string() : " (" + desc + ")";
}

template <herr_t (*Close)(hid_t)>
class Handle {
 public:
  Handle() = default;
  explicit Handle(hid_t id) : id_(id) {}
  ~Handle() { reset(); }
  Handle(Handle&& o) noexcept : id_(std::exchange(o.id_, -1)) {}
  Handle& operator=(Handle&& o) noexcept {
    if (this != &o) {
      reset();
      id_ = std::exchange(o.id_, -1);
    }
    return *this;
  }
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;

  hid_t get() const { return id_; }
  bool valid() const { return id_ >= 0; }
  void reset() {
    if (id_ >= 0) Close(id_);
    id_ = -1;
  }
  /// Closes now and reports whether libhdf5 succeeded (flushes for files).
  bool close() {
    const herr_t r = id_ >= 0 ? Close(id_) : 0;
    id_ = -1;
    return r >= 0;
  }

 private:
  hid_t id_ = -1;
};

using FileH = Handle<H5Fclose>;
using GroupH = Handle<H5Gclose>;
using DatasetH = Handle<H5Dclose>;
using SpaceH = Handle<H5Sclose>;
using PlistH = Handle<H5Pclose>;
using AttrH = Handle<H5Aclose>;
using TypeH = Handle<H5Tclose>;

/// File access for the files awm writes: the 1.8+ file format, whose
/// superblock, object headers and B-trees carry checksums that libhdf5
/// verifies on read, so damaged metadata is refused ("incorrect metadata
/// checksum") instead of being parsed (libhdf5 1.10's parser is not safe on
/// damaged metadata). Readable by HDF5 >= 1.8 (h5py included).
inline hid_t checksummed_file_access() {
  const hid_t fapl = H5Pcreate(H5P_FILE_ACCESS);
  if (fapl >= 0) H5Pset_libver_bounds(fapl, H5F_LIBVER_V18, H5F_LIBVER_LATEST);
  return fapl;
}

/// True when dataset `ds` has no filters (no compression) and stores fewer
/// bytes than the `declared` ones its shape and type call for: a damaged or
/// forged file, whose reads would return data that is not there. Writes the
/// stored size to `stored`.
inline bool stores_fewer_bytes(hid_t ds, hsize_t declared, hsize_t* stored) {
  *stored = H5Dget_storage_size(ds);
  const hid_t dcpl = H5Dget_create_plist(ds);
  const int filters = dcpl >= 0 ? H5Pget_nfilters(dcpl) : 0;
  if (dcpl >= 0) H5Pclose(dcpl);
  return filters == 0 && *stored < declared;
}

template <class T>
struct H5Of;
template <>
struct H5Of<uint8_t> {
  static hid_t mem() { return H5T_NATIVE_UINT8; }
  static hid_t file() { return H5T_STD_U8LE; }
};
template <>
struct H5Of<int32_t> {
  static hid_t mem() { return H5T_NATIVE_INT32; }
  static hid_t file() { return H5T_STD_I32LE; }
};
template <>
struct H5Of<int64_t> {
  static hid_t mem() { return H5T_NATIVE_INT64; }
  static hid_t file() { return H5T_STD_I64LE; }
};
template <>
struct H5Of<uint64_t> {
  static hid_t mem() { return H5T_NATIVE_UINT64; }
  static hid_t file() { return H5T_STD_U64LE; }
};
template <>
struct H5Of<float> {
  static hid_t mem() { return H5T_NATIVE_FLOAT; }
  static hid_t file() { return H5T_IEEE_F32LE; }
};

}  // namespace awm::h5
