// DeviceBuffer<T>: a move-only OpenCL buffer that knows its element count and its name, which
// appears in every error message about it.
#pragma once

#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "nerfcl/cl/check.h"
#include "nerfcl/cl/opencl.h"

namespace nerfcl {

class Context;

template <typename T>
class DeviceBuffer {
  static_assert(std::is_trivially_copyable<T>::value, "device buffers hold trivially copyable values");

 public:
  DeviceBuffer() = default;
  // Allocates count elements (at least one element is allocated, as OpenCL forbids empty buffers).
  DeviceBuffer(Context& context, std::size_t count, std::string name);
  DeviceBuffer(Context& context, const std::vector<T>& host, std::string name)
      : DeviceBuffer(context, host.size(), std::move(name)) {
    upload(host);
  }

  // Moves leave the source empty; the destructor returns the bytes to the context's tally.
  DeviceBuffer(DeviceBuffer&& other) noexcept { take(other); }
  DeviceBuffer& operator=(DeviceBuffer&& other) noexcept {
    if (this != &other) {
      release();
      take(other);
    }
    return *this;
  }
  ~DeviceBuffer() { release(); }
  DeviceBuffer(const DeviceBuffer&) = delete;
  DeviceBuffer& operator=(const DeviceBuffer&) = delete;

  std::size_t size() const { return count_; }
  std::size_t bytes() const { return count_ * sizeof(T); }
  const std::string& name() const { return name_; }
  bool empty() const { return count_ == 0; }
  cl_mem raw() const { return buffer_(); }
  const cl::Buffer& buffer() const { return buffer_; }

  // Blocking copies; offsets and counts in elements, checked against size().
  void upload(const T* host, std::size_t count, std::size_t offset = 0);
  void upload(const std::vector<T>& host, std::size_t offset = 0) { upload(host.data(), host.size(), offset); }
  void download(T* host, std::size_t count, std::size_t offset = 0) const;
  std::vector<T> download() const {
    std::vector<T> host(count_);
    download(host.data(), count_);
    return host;
  }
  // Sets count elements from offset to value (clEnqueueFillBuffer, non-blocking, in queue order).
  void fill(const T& value, std::size_t offset = 0, std::size_t count = SIZE_MAX);
  // Copies count elements from src[src_offset] to this[dst_offset] on the device, in queue order.
  void copy_from(const DeviceBuffer& src, std::size_t count, std::size_t src_offset = 0, std::size_t dst_offset = 0);

 private:
  Context* context_ = nullptr;
  cl::Buffer buffer_;
  std::size_t count_ = 0;
  std::string name_;

  std::size_t allocated_ = 0;  // bytes charged to the context's tally (0 when empty or moved from)

  void check_range(const char* what, std::size_t offset, std::size_t count) const;
  void take(DeviceBuffer& other) noexcept {
    context_ = std::exchange(other.context_, nullptr);
    buffer_ = std::move(other.buffer_);
    count_ = std::exchange(other.count_, 0);
    name_ = std::move(other.name_);
    allocated_ = std::exchange(other.allocated_, 0);
  }
  void release() noexcept;
};

}  // namespace nerfcl

#include "nerfcl/cl/context.h"

namespace nerfcl {

template <typename T>
DeviceBuffer<T>::DeviceBuffer(Context& context, std::size_t count, std::string name)
    : context_(&context), count_(count), name_(std::move(name)) {
  cl_int status = CL_SUCCESS;
  const std::size_t bytes = std::max<std::size_t>(count, 1) * sizeof(T);
  context.reserve_device_memory(name_, bytes);  // DeviceMemoryError when the device cannot hold it
  buffer_ = cl::Buffer(context.context(), CL_MEM_READ_WRITE, bytes, nullptr, &status);
  if (status != CL_SUCCESS) context.return_device_memory(bytes);
  NERFCL_CL_CHECK_CTX(status, "allocating buffer '" + name_ + "' of " + std::to_string(count) + " elements (" +
                                  std::to_string(bytes) + " bytes)");
  allocated_ = bytes;
}

template <typename T>
void DeviceBuffer<T>::release() noexcept {
  if (context_ && allocated_ > 0) context_->return_device_memory(allocated_);
  allocated_ = 0;
}

template <typename T>
void DeviceBuffer<T>::check_range(const char* what, std::size_t offset, std::size_t count) const {
  require(context_ != nullptr, std::string(what) + " on unallocated buffer '" + name_ + "'");
  if (offset > count_ || count > count_ - offset)
    throw Error(std::string(what) + " of " + std::to_string(count) + " elements at offset " + std::to_string(offset) +
                " exceeds buffer '" + name_ + "' of " + std::to_string(count_) + " elements");
}

template <typename T>
void DeviceBuffer<T>::upload(const T* host, std::size_t count, std::size_t offset) {
  check_range("upload", offset, count);
  if (count == 0) return;
  NERFCL_CL_CHECK_CTX(
      context_->queue().enqueueWriteBuffer(buffer_, CL_TRUE, offset * sizeof(T), count * sizeof(T), host),
      "upload to '" + name_ + "'");
}

template <typename T>
void DeviceBuffer<T>::download(T* host, std::size_t count, std::size_t offset) const {
  check_range("download", offset, count);
  if (count == 0) return;
  NERFCL_CL_CHECK_CTX(
      context_->queue().enqueueReadBuffer(buffer_, CL_TRUE, offset * sizeof(T), count * sizeof(T), host),
      "download from '" + name_ + "'");
}

template <typename T>
void DeviceBuffer<T>::fill(const T& value, std::size_t offset, std::size_t count) {
  if (count == SIZE_MAX) count = count_ >= offset ? count_ - offset : 0;
  check_range("fill", offset, count);
  if (count == 0) return;
  NERFCL_CL_CHECK_CTX(context_->queue().enqueueFillBuffer(buffer_, value, offset * sizeof(T), count * sizeof(T)),
                      "fill of '" + name_ + "'");
}

template <typename T>
void DeviceBuffer<T>::copy_from(const DeviceBuffer& src, std::size_t count, std::size_t src_offset,
                                std::size_t dst_offset) {
  src.check_range("copy source", src_offset, count);
  check_range("copy destination", dst_offset, count);
  if (count == 0) return;
  NERFCL_CL_CHECK_CTX(context_->queue().enqueueCopyBuffer(src.buffer_, buffer_, src_offset * sizeof(T),
                                                          dst_offset * sizeof(T), count * sizeof(T)),
                      "copy '" + src.name_ + "' -> '" + name_ + "'");
}

}  // namespace nerfcl
