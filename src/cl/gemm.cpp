// The GEMM entry point: shape checks, the routing to CLBlast or nerfcl's CPU kernel, and the CLBlast
// wrapper (one reusable temporary buffer per context, status -> Error). The only file of nerfcl that
// calls CLBlast routines.
#include "nerfcl/cl/gemm.h"

#include <clblast.h>

#include <map>
#include <mutex>
#include <sstream>
#include <tuple>

#include "nerfcl/cl/gemm_cpu.h"

namespace nerfcl {

bool GemmShape::operator<(const GemmShape& o) const {
  return std::tie(m, n, k, trans_a, trans_b) < std::tie(o.m, o.n, o.k, o.trans_a, o.trans_b);
}

const char* gemm_engine_name(GemmEngine engine) { return engine == GemmEngine::Nerfcl ? "nerfcl" : "clblast"; }

GemmEngine parse_gemm_engine(const std::string& name) {
  if (name == "nerfcl") return GemmEngine::Nerfcl;
  if (name == "clblast") return GemmEngine::Clblast;
  throw Error("unknown GEMM engine '" + name + "' (expected clblast or nerfcl)");
}

std::string GemmRouting::to_string() const {
  if (*this == all(engine[0][0])) return std::string(gemm_engine_name(engine[0][0])) + " for every product";
  std::string out;
  for (int ta = 0; ta < 2; ++ta)
    for (int tb = 0; tb < 2; ++tb)
      out += std::string(out.empty() ? "" : ", ") + (ta ? "A^T" : "A") + (tb ? " B^T " : " B ") +
             gemm_engine_name(engine[ta][tb]);
  return out;
}

std::string GemmShape::to_string() const {
  std::ostringstream out;
  out << "m=" << m << " n=" << n << " k=" << k << (trans_a ? " A^T" : " A") << (trans_b ? " B^T" : " B");
  return out.str();
}

namespace {

const char* clblast_status_name(clblast::StatusCode status) {
  using S = clblast::StatusCode;
  switch (status) {
    case S::kSuccess:
      return "kSuccess";
    case S::kOpenCLCompilerNotAvailable:
      return "kOpenCLCompilerNotAvailable";
    case S::kTempBufferAllocFailure:
      return "kTempBufferAllocFailure";
    case S::kOpenCLOutOfResources:
      return "kOpenCLOutOfResources";
    case S::kOpenCLOutOfHostMemory:
      return "kOpenCLOutOfHostMemory";
    case S::kOpenCLBuildProgramFailure:
      return "kOpenCLBuildProgramFailure";
    case S::kInvalidValue:
      return "kInvalidValue";
    case S::kInvalidCommandQueue:
      return "kInvalidCommandQueue";
    case S::kInvalidMemObject:
      return "kInvalidMemObject";
    case S::kInvalidBinary:
      return "kInvalidBinary";
    case S::kInvalidBuildOptions:
      return "kInvalidBuildOptions";
    case S::kInvalidProgram:
      return "kInvalidProgram";
    case S::kInvalidProgramExecutable:
      return "kInvalidProgramExecutable";
    case S::kInvalidKernelName:
      return "kInvalidKernelName";
    case S::kInvalidKernelDefinition:
      return "kInvalidKernelDefinition";
    case S::kInvalidKernel:
      return "kInvalidKernel";
    case S::kInvalidArgIndex:
      return "kInvalidArgIndex";
    case S::kInvalidArgValue:
      return "kInvalidArgValue";
    case S::kInvalidArgSize:
      return "kInvalidArgSize";
    case S::kInvalidKernelArgs:
      return "kInvalidKernelArgs";
    case S::kInvalidLocalNumDimensions:
      return "kInvalidLocalNumDimensions";
    case S::kInvalidLocalThreadsTotal:
      return "kInvalidLocalThreadsTotal";
    case S::kInvalidLocalThreadsDim:
      return "kInvalidLocalThreadsDim";
    case S::kInvalidGlobalOffset:
      return "kInvalidGlobalOffset";
    case S::kInvalidEventWaitList:
      return "kInvalidEventWaitList";
    case S::kInvalidEvent:
      return "kInvalidEvent";
    case S::kInvalidOperation:
      return "kInvalidOperation";
    case S::kInvalidBufferSize:
      return "kInvalidBufferSize";
    case S::kInvalidGlobalWorkSize:
      return "kInvalidGlobalWorkSize";
    case S::kNotImplemented:
      return "kNotImplemented";
    case S::kInvalidMatrixA:
      return "kInvalidMatrixA";
    case S::kInvalidMatrixB:
      return "kInvalidMatrixB";
    case S::kInvalidMatrixC:
      return "kInvalidMatrixC";
    case S::kInvalidDimension:
      return "kInvalidDimension";
    case S::kInvalidLeadDimA:
      return "kInvalidLeadDimA";
    case S::kInvalidLeadDimB:
      return "kInvalidLeadDimB";
    case S::kInvalidLeadDimC:
      return "kInvalidLeadDimC";
    case S::kInsufficientMemoryA:
      return "kInsufficientMemoryA";
    case S::kInsufficientMemoryB:
      return "kInsufficientMemoryB";
    case S::kInsufficientMemoryC:
      return "kInsufficientMemoryC";
    case S::kInsufficientMemoryTemp:
      return "kInsufficientMemoryTemp";
    case S::kInvalidOverrideKernel:
      return "kInvalidOverrideKernel";
    case S::kMissingOverrideParameter:
      return "kMissingOverrideParameter";
    case S::kInvalidLocalMemUsage:
      return "kInvalidLocalMemUsage";
    case S::kNoDoublePrecision:
      return "kNoDoublePrecision";
    case S::kDatabaseError:
      return "kDatabaseError";
    case S::kUnknownError:
      return "kUnknownError";
    case S::kUnexpectedError:
      return "kUnexpectedError";
    default:
      return "unknown CLBlast status";
  }
}

// Everything that determines CLBlast's temporary-buffer size for one call.
struct TempSizeKey {
  bool ta, tb;
  std::size_t m, n, k, a_offset, lda, b_offset, ldb, c_offset, ldc;
  bool operator<(const TempSizeKey& o) const {
    return std::tie(ta, tb, m, n, k, a_offset, lda, b_offset, ldb, c_offset, ldc) <
           std::tie(o.ta, o.tb, o.m, o.n, o.k, o.a_offset, o.lda, o.b_offset, o.ldb, o.c_offset, o.ldc);
  }
};

// Per-context temporary storage for CLBlast's indirect GEMM (which would otherwise allocate and free
// a buffer on every call). The retained cl::Context keeps the handle used as map key from being
// recycled while the entry exists. Reuse across calls is safe because the queue is in order.
struct Workspace {
  cl::Context context;
  cl::Buffer buffer;
  std::size_t bytes = 0;
  std::map<TempSizeKey, std::size_t> temp_sizes;  // GemmTempBufferSize answers (it queries CLBlast's database)
};

std::mutex& registry_mutex() {
  static std::mutex mutex;
  return mutex;
}
std::map<cl_context, Workspace>& workspaces() {
  static std::map<cl_context, Workspace> map;
  return map;
}

// Kept apart from the workspaces: releasing a workspace (new CLBlast parameters) keeps the routing.
std::map<cl_context, GemmRouting>& routings() {
  static std::map<cl_context, GemmRouting> map;
  return map;
}

struct Recording {
  bool active = false;
  std::vector<GemmShape> shapes;
};
Recording& recording() {
  static Recording r;
  return r;
}

clblast::Transpose to_clblast(Transpose t) {
  return t == Transpose::Yes ? clblast::Transpose::kYes : clblast::Transpose::kNo;
}

// Element count a row-major rows×cols matrix with leading dimension ld spans from its offset.
std::size_t span(std::size_t rows, std::size_t cols, std::size_t ld) { return (rows - 1) * ld + cols; }

void check_operand(const char* which, const DeviceBuffer<float>& buffer, std::size_t offset, std::size_t rows,
                   std::size_t cols, std::size_t ld, const std::string& shape) {
  if (ld < cols)
    throw Error("gemm (" + shape + "): leading dimension of " + which + " ('" + buffer.name() + "') is " +
                std::to_string(ld) + ", smaller than its " + std::to_string(cols) + " columns");
  const std::size_t needed = offset + span(rows, cols, ld);
  if (needed > buffer.size())
    throw Error("gemm (" + shape + "): " + which + " ('" + buffer.name() + "') needs " + std::to_string(needed) +
                " elements (" + std::to_string(rows) + "x" + std::to_string(cols) + ", ld " + std::to_string(ld) +
                ", offset " + std::to_string(offset) + ") but holds " + std::to_string(buffer.size()));
}

std::string describe(Transpose ta, Transpose tb, std::size_t m, std::size_t n, std::size_t k, std::size_t a_offset,
                     std::size_t lda, std::size_t b_offset, std::size_t ldb, std::size_t c_offset, std::size_t ldc) {
  GemmShape shape{m, n, k, ta == Transpose::Yes, tb == Transpose::Yes};
  return shape.to_string() + ", offsets " + std::to_string(a_offset) + "/" + std::to_string(b_offset) + "/" +
         std::to_string(c_offset) + ", ld " + std::to_string(lda) + "/" + std::to_string(ldb) + "/" +
         std::to_string(ldc);
}

}  // namespace

void gemm(Context& ctx, Transpose ta, Transpose tb, std::size_t m, std::size_t n, std::size_t k, float alpha,
          const DeviceBuffer<float>& a, std::size_t a_offset, std::size_t lda, const DeviceBuffer<float>& b,
          std::size_t b_offset, std::size_t ldb, float beta, DeviceBuffer<float>& c, std::size_t c_offset,
          std::size_t ldc) {
  const std::string shape = describe(ta, tb, m, n, k, a_offset, lda, b_offset, ldb, c_offset, ldc);
  if (m == 0 || n == 0) return;
  require(k > 0, "gemm (" + shape + "): k must be positive");
  // Stored shapes (row-major): A is m×k or, transposed, k×m; B is k×n or n×k.
  if (ta == Transpose::No)
    check_operand("A", a, a_offset, m, k, lda, shape);
  else
    check_operand("A", a, a_offset, k, m, lda, shape);
  if (tb == Transpose::No)
    check_operand("B", b, b_offset, k, n, ldb, shape);
  else
    check_operand("B", b, b_offset, n, k, ldb, shape);
  check_operand("C", c, c_offset, m, n, ldc, shape);

  cl_command_queue queue = ctx.raw_queue();
  const TempSizeKey key{
      ta == Transpose::Yes, tb == Transpose::Yes, m, n, k, a_offset, lda, b_offset, ldb, c_offset, ldc};
  const clblast::Layout layout = clblast::Layout::kRowMajor;

  std::lock_guard<std::mutex> lock(registry_mutex());
  if (recording().active) {
    const GemmShape s{m, n, k, ta == Transpose::Yes, tb == Transpose::Yes};
    bool seen = false;
    for (const GemmShape& r : recording().shapes) seen = seen || r == s;
    if (!seen) recording().shapes.push_back(s);
  }
  if (auto route = routings().find(ctx.context()());
      route != routings().end() && route->second.at(ta == Transpose::Yes, tb == Transpose::Yes) == GemmEngine::Nerfcl) {
    gemm_cpu(ctx, ta, tb, m, n, k, alpha, a, a_offset, lda, b, b_offset, ldb, beta, c, c_offset, ldc);
    return;
  }
  Workspace& ws = workspaces()[ctx.context()()];
  if (!ws.context()) ws.context = ctx.context();

  // Sizes the temporary buffer, asking CLBlast unless cached (fresh forces a new answer, after the
  // tuner changed this device's parameters and the cached size turned out too small).
  auto ensure_temp = [&](bool fresh) {
    auto it = ws.temp_sizes.find(key);
    if (fresh || it == ws.temp_sizes.end()) {
      std::size_t bytes = 0;
      const clblast::StatusCode status = clblast::GemmTempBufferSize<float>(
          layout, to_clblast(ta), to_clblast(tb), m, n, k, a_offset, lda, b_offset, ldb, c_offset, ldc, &queue, bytes);
      if (status != clblast::StatusCode::kSuccess)
        throw Error(std::string("clblast::GemmTempBufferSize failed with ") + clblast_status_name(status) + " (" +
                    std::to_string(static_cast<int>(status)) + ") for " + shape);
      it = ws.temp_sizes.insert_or_assign(key, bytes).first;
    }
    if (it->second > ws.bytes) {
      cl_int status = CL_SUCCESS;
      // The old buffer may still be in use by enqueued GEMMs: OpenCL frees it after they finish.
      ws.buffer = cl::Buffer(ws.context, CL_MEM_READ_WRITE, it->second, nullptr, &status);
      NERFCL_CL_CHECK_CTX(status, "allocating " + std::to_string(it->second) + " bytes of GEMM workspace");
      ws.bytes = it->second;
    }
  };
  auto call = [&]() {
    return clblast::Gemm<float>(layout, to_clblast(ta), to_clblast(tb), m, n, k, alpha, a.raw(), a_offset, lda, b.raw(),
                                b_offset, ldb, beta, c.raw(), c_offset, ldc, &queue, nullptr,
                                ws.bytes > 0 ? ws.buffer() : nullptr);
  };
  // With no temporary buffer passed (size 0: CLBlast takes its direct kernel), CLBlast would allocate
  // one itself if it went the indirect way after all; passing nullptr there is still correct.
  ensure_temp(false);
  clblast::StatusCode status = call();
  if (status == clblast::StatusCode::kInsufficientMemoryTemp) {
    ensure_temp(true);
    status = call();
  }
  if (status != clblast::StatusCode::kSuccess)
    throw Error(std::string("clblast::Gemm<float> failed with ") + clblast_status_name(status) + " (" +
                std::to_string(static_cast<int>(status)) + ") for " + shape + "; A '" + a.name() + "', B '" + b.name() +
                "', C '" + c.name() + "' on " + ctx.info().device_name);
}

std::size_t gemm_workspace_bytes(const Context& ctx) {
  std::lock_guard<std::mutex> lock(registry_mutex());
  auto it = workspaces().find(ctx.context()());
  return it == workspaces().end() ? 0 : it->second.bytes;
}

void gemm_release_workspace(const Context& ctx) {
  std::lock_guard<std::mutex> lock(registry_mutex());
  workspaces().erase(ctx.context()());
  gemm_cpu_release(ctx);
}

void set_gemm_routing(const Context& ctx, const GemmRouting& routing) {
  std::lock_guard<std::mutex> lock(registry_mutex());
  routings()[ctx.context()()] = routing;
}

GemmRouting gemm_routing(const Context& ctx) {
  std::lock_guard<std::mutex> lock(registry_mutex());
  auto it = routings().find(ctx.context()());
  return it == routings().end() ? GemmRouting{} : it->second;
}

void gemm_release_context(const Context& ctx) noexcept {
  try {
    gemm_release_workspace(ctx);
    std::lock_guard<std::mutex> lock(registry_mutex());
    routings().erase(ctx.context()());
  } catch (...) {
  }
  (void)clblast::ClearCache();  // a status, not an exception: nothing to do about a failure at teardown
}

GemmShapeRecorder::GemmShapeRecorder() {
  std::lock_guard<std::mutex> lock(registry_mutex());
  require(!recording().active, "only one GemmShapeRecorder may be alive at a time");
  recording().active = true;
  recording().shapes.clear();
}

GemmShapeRecorder::~GemmShapeRecorder() {
  std::lock_guard<std::mutex> lock(registry_mutex());
  recording().active = false;
}

std::vector<GemmShape> GemmShapeRecorder::shapes() const {
  std::lock_guard<std::mutex> lock(registry_mutex());
  return recording().shapes;
}

}  // namespace nerfcl
