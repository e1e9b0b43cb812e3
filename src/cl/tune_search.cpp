// The search behind `nerfcl tune`: CLBlast's GEMM parameter constraints, the candidate spaces (a
// short CPU list, the classic sampled GPU space), and the staged search (indirect kernel, helper
// kernels, direct kernel, direct/indirect threshold), each candidate verified before it counts.
#include <CL/cl.h>
#include <clblast.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <random>
#include <set>

#include "nerfcl/cl/gemm_tuning.h"

namespace nerfcl {

// ---------------------------------------------------------------------------------------------
// Constraints (CLBlast's tuners: src/tuning/kernels/*.hpp, and the kernels' own index arithmetic)

namespace {

std::size_t get(const ClblastParameters& p, const char* name) {
  auto it = p.find(name);
  if (it == p.end()) throw Error(std::string("missing parameter ") + name);
  return it->second;
}
bool multiple(std::size_t x, std::size_t y) { return y != 0 && x % y == 0; }
bool vector_width(std::size_t v) { return v == 1 || v == 2 || v == 4 || v == 8 || v == 16; }
bool flag(std::size_t v) { return v == 0 || v == 1; }

// CLBlast before 1.6.3 computes wrong results with GEMMK=1 when MWG != NWG (CLBlast PR #543).
constexpr bool kGemmk1NeedsSquareTiles =
    CLBLAST_VERSION_MAJOR * 10000 + CLBLAST_VERSION_MINOR * 100 + CLBLAST_VERSION_PATCH < 10603;

std::string xgemm_problem(const ClblastParameters& p, const DeviceInfo& d) {
  const std::size_t gemmk = get(p, "GEMMK"), mwg = get(p, "MWG"), nwg = get(p, "NWG"), kwg = get(p, "KWG"),
                    mdimc = get(p, "MDIMC"), ndimc = get(p, "NDIMC"), mdima = get(p, "MDIMA"), ndimb = get(p, "NDIMB"),
                    kwi = get(p, "KWI"), vwm = get(p, "VWM"), vwn = get(p, "VWN"), sa = get(p, "SA"), sb = get(p, "SB"),
                    kreg = get(p, "KREG");
  if (!flag(gemmk) || !flag(sa) || !flag(sb) || !flag(get(p, "STRM")) || !flag(get(p, "STRN")))
    return "GEMMK, SA, SB, STRM, STRN must be 0 or 1";
  if (!vector_width(vwm) || !vector_width(vwn)) return "VWM and VWN must be 1, 2, 4, 8 or 16";
  if (!kwg || !kwi || !mdimc || !ndimc || !mdima || !ndimb || !kreg) return "tile parameters must be positive";
  if (!multiple(kwg, kwi)) return "KWG must be a multiple of KWI";
  if (!multiple(mwg, mdimc * vwm) || !multiple(nwg, ndimc * vwn))
    return "MWG/(MDIMC·VWM), NWG/(NDIMC·VWN) must be integers";
  if (!multiple(mwg, mdima * vwm) || !multiple(nwg, ndimb * vwn))
    return "MWG/(MDIMA·VWM), NWG/(NDIMB·VWN) must be integers";
  if (mdimc * ndimc > d.max_work_group) return "MDIMC·NDIMC exceeds the device's work-group size";
  if (gemmk == 0) {
    if (kreg != 1) return "KREG must be 1 with GEMMK=0";
    if (!multiple(mdimc * ndimc, mdima) || !multiple(mdimc * ndimc, ndimb))
      return "MDIMC·NDIMC must be a multiple of MDIMA and NDIMB";
    if (!multiple(kwg, mdimc * ndimc / mdima) || !multiple(kwg, mdimc * ndimc / ndimb))
      return "KWG must be a multiple of KDIMA and KDIMB";
  } else {
    if (!multiple(kreg, vwn)) return "KREG must be a multiple of VWN with GEMMK=1";
    if (mdima != mdimc || ndimb != ndimc || sa || sb) return "GEMMK=1 needs MDIMA=MDIMC, NDIMB=NDIMC, SA=SB=0";
    if (kGemmk1NeedsSquareTiles && mwg != nwg) return "GEMMK=1 needs MWG=NWG in CLBlast < 1.6.3";
  }
  if (4 * (sa * kwg * mwg + sb * kwg * nwg) > d.local_memory) return "local memory exceeds the device's";
  return "";
}

std::string direct_problem(const ClblastParameters& p, const DeviceInfo& d) {
  const std::size_t wgd = get(p, "WGD"), mdimcd = get(p, "MDIMCD"), ndimcd = get(p, "NDIMCD"),
                    mdimad = get(p, "MDIMAD"), ndimbd = get(p, "NDIMBD"), kwid = get(p, "KWID"), vwmd = get(p, "VWMD"),
                    vwnd = get(p, "VWND"), pada = get(p, "PADA"), padb = get(p, "PADB");
  if (!flag(pada) || !flag(padb)) return "PADA and PADB must be 0 or 1";
  if (!vector_width(vwmd) || !vector_width(vwnd)) return "VWMD and VWND must be 1, 2, 4, 8 or 16";
  if (!wgd || !mdimcd || !ndimcd || !mdimad || !ndimbd || !kwid) return "tile parameters must be positive";
  if (!multiple(wgd, kwid)) return "WGD must be a multiple of KWID";
  if (!multiple(wgd, mdimcd * vwmd) || !multiple(wgd, ndimcd * vwnd))
    return "WGD/(MDIMCD·VWMD), WGD/(NDIMCD·VWND) must be integers";
  if (!multiple(wgd, mdimad * vwmd) || !multiple(wgd, ndimbd * vwnd))
    return "WGD/(MDIMAD·VWMD), WGD/(NDIMBD·VWND) must be integers";
  if (!multiple(mdimcd * ndimcd, mdimad) || !multiple(mdimcd * ndimcd, ndimbd))
    return "MDIMCD·NDIMCD must be a multiple of MDIMAD and NDIMBD";
  if (!multiple(wgd, mdimcd * ndimcd / mdimad) || !multiple(wgd, mdimcd * ndimcd / ndimbd))
    return "WGD must be a multiple of KDIMAD and KDIMBD";
  if (mdimcd * ndimcd > d.max_work_group) return "MDIMCD·NDIMCD exceeds the device's work-group size";
  if (4 * (wgd * (wgd + pada) + wgd * (wgd + padb)) > d.local_memory) return "local memory exceeds the device's";
  return "";
}

std::string helper_problem(const std::string& kernel, const ClblastParameters& p, const DeviceInfo& d) {
  auto positive = [&](std::initializer_list<const char*> names) {
    for (const char* n : names)
      if (get(p, n) == 0) return false;
    return true;
  };
  if (kernel == "Copy") {
    if (!positive({"COPY_DIMX", "COPY_DIMY", "COPY_WPT"}) || !vector_width(get(p, "COPY_VW"))) return "bad Copy sizes";
    if (get(p, "COPY_DIMX") * get(p, "COPY_DIMY") > d.max_work_group) return "Copy work-group too large";
  } else if (kernel == "Pad") {
    if (!positive({"PAD_DIMX", "PAD_DIMY", "PAD_WPTX", "PAD_WPTY"})) return "bad Pad sizes";
    if (get(p, "PAD_DIMX") * get(p, "PAD_DIMY") > d.max_work_group) return "Pad work-group too large";
  } else if (kernel == "Transpose") {
    const std::size_t dim = get(p, "TRA_DIM"), wpt = get(p, "TRA_WPT");
    if (!dim || !vector_width(wpt) || !flag(get(p, "TRA_PAD")) || !flag(get(p, "TRA_SHUFFLE")))
      return "bad Transpose sizes";
    if (dim * dim > d.max_work_group) return "Transpose work-group too large";
    if (4 * dim * wpt * (dim * wpt + get(p, "TRA_PAD")) > d.local_memory) return "Transpose local memory too large";
  } else if (kernel == "Padtranspose") {
    const std::size_t tile = get(p, "PADTRA_TILE"), wpt = get(p, "PADTRA_WPT");
    if (!tile || !wpt || !flag(get(p, "PADTRA_PAD"))) return "bad Padtranspose sizes";
    if (tile * tile > d.max_work_group) return "Padtranspose work-group too large";
    if (4 * tile * wpt * (tile * wpt + get(p, "PADTRA_PAD")) > d.local_memory)
      return "Padtranspose local memory too large";
  }
  return "";
}

}  // namespace

std::string gemm_parameters_problem(const GemmParameters& parameters, const DeviceInfo& device) {
  for (const auto& [kernel, values] : parameters) {
    std::string problem;
    try {
      if (kernel == "Xgemm")
        problem = xgemm_problem(values, device);
      else if (kernel == "XgemmDirect")
        problem = direct_problem(values, device);
      else
        problem = helper_problem(kernel, values, device);
    } catch (const Error& error) {
      problem = error.what();
    }
    if (!problem.empty()) return kernel + " (" + format_parameters(values) + "): " + problem;
  }
  return "";
}

// ---------------------------------------------------------------------------------------------
// Candidate spaces

namespace {

std::size_t preferred_float_width(const DeviceInfo& d) {
  cl_uint width = 0;
  if (clGetDeviceInfo(d.device, CL_DEVICE_PREFERRED_VECTOR_WIDTH_FLOAT, sizeof(width), &width, nullptr) != CL_SUCCESS)
    return 4;
  return std::clamp<std::size_t>(width, 4, 16);
}

// CPU (PoCL and the like): a work-group runs as a loop on one core, so few work-items each with a
// register tile that fills the vector registers: GEMMK=1 (2-D register tiling; row-major A and C
// need no transposition there, which GEMMK=0 would need for both) with MWI/VWM × NWI accumulators.
// Measured on a 2-core AVX-512 EPYC with PoCL 3.1 at 16384×256×256 (A·B^T): (64, 16, 8, 8, 8) 138
// and (128, 32, 8, 8, 8) 143 GFLOP/s vs OpenBLAS 160; GEMMK=0 kernels stay below 65 before their
// A and C transposes (which cost more than the GEMM itself on PoCL).
std::vector<ClblastParameters> cpu_xgemm_space(const DeviceInfo& d) {
  const std::size_t vw = preferred_float_width(d);
  struct Tile {
    std::size_t wg, mwi, nwi, vwn, kreg;
  };
  const std::vector<Tile> tiles = {{64, 16, 8, 8, 8},  {128, 32, 8, 8, 8}, {64, 16, 16, 8, 8},  {128, 16, 16, 8, 8},
                                   {64, 32, 8, 8, 8},  {64, 16, 8, 4, 4},  {64, 16, 8, 16, 16}, {128, 16, 8, 8, 8},
                                   {32, 16, 8, 8, 8},  {64, 8, 8, 8, 8},   {64, 16, 4, 4, 4},   {128, 32, 16, 8, 8},
                                   {64, 16, 8, 8, 16}, {64, 32, 4, 4, 4}};
  std::vector<ClblastParameters> space;
  for (const Tile& t : tiles) {
    const std::size_t vwm = std::min(vw, t.mwi);
    space.push_back({{"GEMMK", 1},
                     {"MWG", t.wg},
                     {"NWG", t.wg},
                     {"KWG", 1},
                     {"MDIMC", t.wg / t.mwi},
                     {"NDIMC", t.wg / t.nwi},
                     {"MDIMA", t.wg / t.mwi},
                     {"NDIMB", t.wg / t.nwi},
                     {"KWI", 1},
                     {"VWM", vwm},
                     {"VWN", t.vwn},
                     {"STRM", 0},
                     {"STRN", 0},
                     {"SA", 0},
                     {"SB", 0},
                     {"KREG", t.kreg}});
  }
  // Two GEMMK=0 tilings, for CPUs where the kernel-0 path wins.
  for (std::size_t wg : {64, 128})
    space.push_back({{"GEMMK", 0},
                     {"MWG", wg},
                     {"NWG", 64},
                     {"KWG", 16},
                     {"MDIMC", wg / 16},
                     {"NDIMC", 8},
                     {"MDIMA", wg / 16},
                     {"NDIMB", 8},
                     {"KWI", 2},
                     {"VWM", std::min<std::size_t>(vw, 16)},
                     {"VWN", 8},
                     {"STRM", 0},
                     {"STRN", 0},
                     {"SA", 0},
                     {"SB", 0},
                     {"KREG", 1}});
  return space;
}

// GPUs: CLBlast's own search spaces (GEMMK=0 with local memory, and GEMMK=1), randomly sampled.
std::vector<ClblastParameters> gpu_xgemm_space(std::uint32_t seed, std::size_t count) {
  std::mt19937 generator(seed);
  auto pick = [&](std::initializer_list<std::size_t> values) {
    return *(values.begin() + generator() % values.size());
  };
  std::vector<ClblastParameters> space;
  for (std::size_t i = 0; i < count * 4 && space.size() < count; ++i) {
    if (i % 4 != 3) {
      const std::size_t mdimc = pick({8, 16, 32}), ndimc = pick({8, 16, 32}), s = pick({0, 1});
      space.push_back({{"GEMMK", 0},
                       {"MWG", pick({32, 64, 128})},
                       {"NWG", pick({32, 64, 128})},
                       {"KWG", pick({16, 32})},
                       {"MDIMC", mdimc},
                       {"NDIMC", ndimc},
                       {"MDIMA", mdimc},
                       {"NDIMB", ndimc},
                       {"KWI", 2},
                       {"VWM", pick({1, 2, 4, 8})},
                       {"VWN", pick({1, 2, 4, 8})},
                       {"STRM", pick({0, 1})},
                       {"STRN", pick({0, 1})},
                       {"SA", s},
                       {"SB", s},
                       {"KREG", 1}});
    } else {
      const std::size_t wg = pick({16, 32, 64, 128}), mdimc = pick({4, 8, 16}), ndimc = pick({4, 8, 16});
      space.push_back({{"GEMMK", 1},
                       {"MWG", wg},
                       {"NWG", wg},
                       {"KWG", 1},
                       {"MDIMC", mdimc},
                       {"NDIMC", ndimc},
                       {"MDIMA", mdimc},
                       {"NDIMB", ndimc},
                       {"KWI", 1},
                       {"VWM", pick({1, 2, 4})},
                       {"VWN", pick({1, 2, 4})},
                       {"STRM", 0},
                       {"STRN", 0},
                       {"SA", 0},
                       {"SB", 0},
                       {"KREG", pick({1, 2, 4})}});
    }
  }
  return space;
}

// Helper kernels. CLBlast transposes with "Transpose" when both sizes are multiples of
// TRA_DIM·TRA_WPT, else with "Padtranspose"; a TRA_DIM of 3 therefore hands every transposition
// of these shapes to Padtranspose. Measured on the 2-core EPYC with PoCL 3.1 (transposing
// 16384×256 floats, CPU time): Transpose 8 ms whatever its parameters; Padtranspose with 64×64
// scalar work-items 2.7 ms, with its defaults 8 ms (PoCL runs a work-group as a loop it vectorises
// across work-items, so big groups of scalar work-items suit it). Pad (64, 1, 1, 4) copies the
// k = 63 operands 2x faster than its defaults. The Copy kernel never runs here (it only copies
// operands that need no padding, which the GEMM routine uses in place).
std::vector<GemmParameters> helper_space(bool cpu) {
  auto transpose = [](std::size_t dim, std::size_t wpt, std::size_t pad, std::size_t shuffle) {
    return ClblastParameters{{"TRA_DIM", dim}, {"TRA_WPT", wpt}, {"TRA_PAD", pad}, {"TRA_SHUFFLE", shuffle}};
  };
  auto padtranspose = [](std::size_t tile, std::size_t wpt, std::size_t pad) {
    return ClblastParameters{{"PADTRA_TILE", tile}, {"PADTRA_WPT", wpt}, {"PADTRA_PAD", pad}};
  };
  auto pad = [](std::size_t dx, std::size_t dy, std::size_t wx, std::size_t wy) {
    return ClblastParameters{{"PAD_DIMX", dx}, {"PAD_DIMY", dy}, {"PAD_WPTX", wx}, {"PAD_WPTY", wy}};
  };
  if (cpu)
    return {{{"Transpose", transpose(3, 1, 0, 0)}, {"Padtranspose", padtranspose(64, 1, 0)}},
            {{"Transpose", transpose(3, 1, 0, 0)}, {"Padtranspose", padtranspose(32, 1, 0)}},
            {{"Padtranspose", padtranspose(16, 4, 0)}},
            {{"Pad", pad(64, 1, 1, 4)}},
            {{"Pad", pad(32, 4, 2, 2)}}};
  return {{{"Transpose", transpose(16, 4, 1, 0)}},
          {{"Transpose", transpose(8, 4, 1, 1)}},
          {{"Transpose", transpose(32, 2, 1, 0)}},
          {{"Padtranspose", padtranspose(16, 2, 1)}},
          {{"Padtranspose", padtranspose(8, 4, 1)}},
          {{"Padtranspose", padtranspose(32, 1, 1)}},
          {{"Pad", pad(32, 8, 1, 2)}},
          {{"Pad", pad(16, 16, 2, 1)}}};
}

// Direct kernel: on CPUs only vector widths up to 2, since PoCL builds of the whole GEMM program
// (rebuilt per candidate) took 100+ s with 4- to 16-wide direct kernels, against ~7 s with these.
std::vector<ClblastParameters> direct_space(bool cpu) {
  auto make = [](std::size_t wgd, std::size_t mdimcd, std::size_t ndimcd, std::size_t kwid, std::size_t vwmd,
                 std::size_t vwnd, std::size_t pad) {
    return ClblastParameters{{"WGD", wgd},       {"MDIMCD", mdimcd}, {"NDIMCD", ndimcd}, {"MDIMAD", mdimcd},
                             {"NDIMBD", ndimcd}, {"KWID", kwid},     {"VWMD", vwmd},     {"VWND", vwnd},
                             {"PADA", pad},      {"PADB", pad}};
  };
  if (cpu) return {make(32, 8, 8, 2, 2, 2, 0), make(16, 4, 4, 2, 2, 2, 0)};
  return {make(32, 8, 8, 2, 2, 2, 1), make(64, 16, 16, 8, 2, 2, 1), make(32, 16, 16, 2, 1, 1, 1),
          make(64, 8, 8, 2, 4, 4, 1), make(16, 8, 8, 2, 1, 1, 1),   make(32, 8, 8, 8, 4, 4, 1)};
}

// ---------------------------------------------------------------------------------------------
// The search

double now_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

constexpr std::size_t kAlwaysIndirect = 0;       // m·n·k < 0³ never holds
constexpr std::size_t kAlwaysDirect = 1u << 20;  // (2^20)³ = 2^60 exceeds every GEMM here
constexpr double kPruneFactor = 1.3;             // drop candidates this much slower on the first shape
constexpr std::size_t kSamples = 48;             // sampled entries checked per shape and candidate
constexpr double kInf = std::numeric_limits<double>::infinity();

// Per shape: the cost the search minimises and the wall-clock minimum reports show (seconds;
// +Inf where not measured).
struct Measured {
  std::vector<double> cost, wall;
};

class Search {
 public:
  Search(Context& ctx, const GemmTuneOptions& options)
      : ctx_(ctx),
        options_(options),
        shapes_(options.shapes.empty() ? vanilla_gemm_shapes(options.rows) : options.shapes),
        operands_(ctx, plain_shapes(shapes_)),
        start_(now_seconds()),
        cpu_(ctx.info().is_cpu()) {
    require(!shapes_.empty(), "tune_gemm: no shapes to tune");
    // The first shape timed per candidate, for pruning: where most of the step's FLOPs are.
    for (std::size_t i = 1; i < shapes_.size(); ++i)
      if (weight(i) > weight(representative_)) representative_ = i;
    order_.push_back(representative_);
    for (std::size_t i = 0; i < shapes_.size(); ++i)
      if (i != representative_) order_.push_back(i);
  }

  GemmTuning run();

 private:
  Context& ctx_;
  const GemmTuneOptions& options_;
  std::vector<WeightedGemmShape> shapes_;
  GemmOperands operands_;
  double start_;
  // On a CPU device the cost of a call is its process CPU time over the compute units: the same
  // as wall time on an idle machine with perfectly parallel kernels, and far steadier than wall
  // time when other processes share the cores (wall time there follows their load, not the kernel).
  bool cpu_;
  std::size_t representative_ = 0;
  std::vector<std::size_t> order_;  // representative first
  GemmParameters best_;             // every kernel's parameters, the best found so far
  Measured best_measured_;          // of best_, with every shape forced through the indirect kernel
  std::size_t candidates_ = 0, rejected_ = 0;
  std::string stage_;
  std::size_t stage_done_ = 0, stage_total_ = 0;
  std::string failure_;  // why the last evaluation failed ("" when pruned)

  static std::vector<GemmShape> plain_shapes(const std::vector<WeightedGemmShape>& shapes) {
    std::vector<GemmShape> plain;
    for (const WeightedGemmShape& s : shapes) plain.push_back(s.shape);
    return plain;
  }
  double weight(std::size_t i) const { return shapes_[i].shape.flops() * shapes_[i].count; }
  double elapsed() const { return now_seconds() - start_; }
  double cost(const GemmTiming& t) const {
    return cpu_ ? t.cpu_min_s / std::max(1u, ctx_.info().compute_units) : t.min_s;
  }
  double total(const std::vector<double>& seconds) const {
    double t = 0;
    for (std::size_t i = 0; i < shapes_.size(); ++i) t += shapes_[i].count * seconds[i];
    return t;
  }
  double gflops(double total_seconds) const {
    double f = 0;
    for (std::size_t i = 0; i < shapes_.size(); ++i) f += weight(i);
    return total_seconds > 0 && std::isfinite(total_seconds) ? f / total_seconds * 1e-9 : 0.0;
  }
  std::string rate(double total_seconds) const { return std::to_string(static_cast<int>(gflops(total_seconds))); }

  void report(const std::string& message) {
    if (!options_.progress) return;
    GemmTuneProgress p;
    p.stage = stage_;
    p.done = stage_done_;
    p.total = stage_total_;
    p.elapsed_s = elapsed();
    p.limit_s = options_.time_limit_s;
    p.best_gflops = best_measured_.cost.empty() ? 0.0 : gflops(total(best_measured_.cost));
    p.message = message;
    options_.progress(p);
  }
  bool may_continue(double fraction) const {
    return elapsed() < fraction * options_.time_limit_s &&
           (options_.max_candidates_per_stage == 0 || stage_done_ < options_.max_candidates_per_stage);
  }
  void begin_stage(const std::string& name, std::size_t total) {
    stage_ = name;
    stage_done_ = 0;
    stage_total_ = options_.max_candidates_per_stage ? std::min(total, options_.max_candidates_per_stage) : total;
  }
  static GemmParameters with(const GemmParameters& base, const GemmParameters& changes, std::size_t threshold) {
    GemmParameters p = base;
    for (const auto& [kernel, values] : changes)
      for (const auto& [name, value] : values) p[kernel][name] = value;
    p["GemmRoutine"]["XGEMM_MIN_INDIRECT_SIZE"] = threshold;
    return p;
  }

  // Applies a candidate after checking CLBlast's constraints (throws Error when invalid).
  void apply(const GemmParameters& parameters);
  // Times shape i with the applied parameters and checks sampled entries (throws Error when wrong).
  GemmTiming measure(std::size_t i, int min_reps);
  // apply, then the shapes in order_ (the representative decides pruning against prune_cost, then
  // the small-shape verification runs). Nothing when the candidate failed (failure_ says why) or
  // was pruned (failure_ empty).
  std::optional<Measured> evaluate(const GemmParameters& parameters, double prune_cost);
  // A candidate of an indirect stage: evaluated, and when it looks better than best_, measured
  // again together with best_ (both rebuild from caches), so a change in the machine's load
  // between the two measurements does not decide. Returns a one-line outcome.
  std::string try_indirect(const GemmParameters& candidate, double prune_cost);
  // Stage 5 (CPU devices): every shape timed with best_ through CLBlast and through nerfcl's kernel
  // (verified like a candidate); per transpose combination the engine with the smaller count-weighted
  // total wins (ties and combinations without shapes: CLBlast). A failing kernel leaves CLBlast everywhere.
  GemmRouting choose_engines();
};

GemmRouting Search::choose_engines() {
  begin_stage("engines", 1);
  GemmRouting chosen;
  if (!cpu_) {  // one work-item per work-group: written for CPU cores, it would crawl on a GPU
    set_gemm_routing(ctx_, chosen);
    stage_done_ = 1;
    report("not a CPU device: CLBlast runs every GEMM");
    return chosen;
  }
  std::vector<double> clblast(shapes_.size()), own(shapes_.size());
  try {
    apply(best_);
    set_gemm_routing(ctx_, GemmRouting{});
    for (std::size_t i = 0; i < shapes_.size(); ++i) clblast[i] = cost(measure(i, 2));
    set_gemm_routing(ctx_, GemmRouting::all(GemmEngine::Nerfcl));
    const std::string small = verify_gemm_small_shapes(ctx_);
    if (!small.empty()) throw Error("wrong results: " + small);
    for (std::size_t i = 0; i < shapes_.size(); ++i) own[i] = cost(measure(i, 2));
  } catch (const std::exception& error) {
    ctx_.queue().finish();
    ++rejected_;
    set_gemm_routing(ctx_, chosen);
    report(std::string("nerfcl's kernel rejected: ") + error.what() + "; CLBlast runs every GEMM");
    return chosen;
  }
  double by_engine[2][2][2] = {};  // [trans_a][trans_b][clblast, nerfcl] count-weighted seconds
  for (std::size_t i = 0; i < shapes_.size(); ++i) {
    const GemmShape& s = shapes_[i].shape;
    by_engine[s.trans_a][s.trans_b][0] += shapes_[i].count * clblast[i];
    by_engine[s.trans_a][s.trans_b][1] += shapes_[i].count * own[i];
  }
  for (int ta = 0; ta < 2; ++ta)
    for (int tb = 0; tb < 2; ++tb)
      if (by_engine[ta][tb][1] < by_engine[ta][tb][0]) chosen.engine[ta][tb] = GemmEngine::Nerfcl;
  set_gemm_routing(ctx_, chosen);
  stage_done_ = 1;
  report("CLBlast " + rate(total(clblast)) + " GFLOP/s, nerfcl's kernel " + rate(total(own)) + ": " +
         chosen.to_string());
  return chosen;
}

void Search::apply(const GemmParameters& parameters) {
  const std::string problem = gemm_parameters_problem(parameters, ctx_.info());
  if (!problem.empty()) throw Error(problem);
  // Programs of earlier candidates are not needed again soon: free them (PoCL's own disk cache
  // makes rebuilding a known parameter set cheap).
  clblast::ClearCache();
  override_gemm_parameters(ctx_, parameters);
}

GemmTiming Search::measure(std::size_t i, int min_reps) {
  const GemmShape& shape = shapes_[i].shape;
  const GemmTiming t = time_gemm(operands_, shape, options_.measure_s, min_reps, 200);
  const double error = operands_.max_error(shape, kSamples, static_cast<std::uint32_t>(candidates_ + i));
  if (!(error <= kGemmCheckTolerance))
    throw Error("wrong results for " + shape.to_string() + " (normalised error " + std::to_string(error) + ")");
  return t;
}

std::optional<Measured> Search::evaluate(const GemmParameters& parameters, double prune_cost) {
  failure_.clear();
  Measured m{std::vector<double>(shapes_.size(), kInf), std::vector<double>(shapes_.size(), kInf)};
  try {
    apply(parameters);
    for (std::size_t n = 0; n < order_.size(); ++n) {
      const std::size_t i = order_[n];
      const GemmTiming t = measure(i, 2);
      m.cost[i] = cost(t);
      m.wall[i] = t.min_s;
      if (n == 0) {
        if (prune_cost > 0 && m.cost[i] > kPruneFactor * prune_cost) return std::nullopt;
        const std::string small = verify_gemm_small_shapes(ctx_);
        if (!small.empty()) throw Error("wrong results: " + small);
      }
    }
  } catch (const std::exception& error) {
    failure_ = error.what();
    ctx_.queue().finish();
    return std::nullopt;
  }
  return m;
}

std::string Search::try_indirect(const GemmParameters& candidate, double prune_cost) {
  ++candidates_;
  const std::optional<Measured> first = evaluate(candidate, prune_cost);
  ++stage_done_;
  if (!first) {
    if (!failure_.empty()) {
      ++rejected_;
      return "rejected: " + failure_;
    }
    return "pruned on " + shapes_[representative_].shape.to_string();
  }
  const double challenger = total(first->cost);
  std::string outcome = rate(challenger) + " GFLOP/s";
  if (best_measured_.cost.empty()) {  // the first working candidate
    best_ = candidate;
    best_measured_ = *first;
    return outcome;
  }
  if (!(challenger < total(best_measured_.cost))) return outcome;
  if (challenger < 0.75 * total(best_measured_.cost)) {  // far better: no load change explains that
    best_ = candidate;
    best_measured_ = *first;
    return outcome + ": new best";
  }
  // Looks a bit better: measure both again and keep each one's faster measurement per shape.
  const std::optional<Measured> incumbent = evaluate(best_, 0.0);
  const std::optional<Measured> second = evaluate(candidate, 0.0);
  if (!second) return outcome + ", then failed: " + failure_;
  Measured best_of_candidate = *first;
  for (std::size_t i = 0; i < shapes_.size(); ++i) {
    best_of_candidate.cost[i] = std::min(first->cost[i], second->cost[i]);
    best_of_candidate.wall[i] = std::min(first->wall[i], second->wall[i]);
    if (incumbent) {
      best_measured_.cost[i] = std::min(best_measured_.cost[i], incumbent->cost[i]);
      best_measured_.wall[i] = std::min(best_measured_.wall[i], incumbent->wall[i]);
    }
  }
  outcome = rate(total(best_of_candidate.cost)) + " GFLOP/s (best so far " + rate(total(best_measured_.cost)) + ")";
  if (total(best_of_candidate.cost) < total(best_measured_.cost)) {
    best_ = candidate;
    best_measured_ = best_of_candidate;
    outcome += ": new best";
  }
  return outcome;
}

GemmTuning Search::run() {
  GemmTuning result;
  const DeviceInfo& info = ctx_.info();
  result.device_key = info.cache_key();
  result.device_name = info.device_name;
  result.platform = info.platform_name + " " + info.platform_version;
  result.driver = info.driver_version;
  result.clblast_version = clblast_version_string();
  result.date = utc_timestamp();
  result.rows = options_.rows;
  const GemmParameters defaults = default_gemm_parameters(ctx_);
  // Stages 0-4 time CLBlast; nerfcl's kernel is weighed against their outcome in stage 5.
  set_gemm_routing(ctx_, GemmRouting{});

  // Baseline: CLBlast's defaults as they are (with their own direct/indirect threshold).
  begin_stage("baseline", 1);
  std::optional<Measured> before = evaluate(defaults, 0.0);
  if (!before) throw Error("GEMM with CLBlast's default parameters fails on " + info.device_name + ": " + failure_);
  stage_done_ = 1;
  report("CLBlast defaults: " + rate(total(before->cost)) + " GFLOP/s over the step's GEMMs");

  // Stage 1: the indirect kernel, every shape forced through it. CLBlast's defaults come first on
  // GPUs (they are tuned for many) and last on CPUs (where they are slow, so pruning drops them).
  std::vector<ClblastParameters> space;
  if (!cpu_) space.push_back(defaults.at("Xgemm"));
  for (const ClblastParameters& p : cpu_ ? cpu_xgemm_space(info) : gpu_xgemm_space(options_.seed, 40))
    if (xgemm_problem(p, info).empty() && p != defaults.at("Xgemm")) space.push_back(p);
  if (cpu_) space.push_back(defaults.at("Xgemm"));
  begin_stage("Xgemm", space.size());
  for (const ClblastParameters& xgemm : space) {
    if (!may_continue(0.45) && !best_measured_.cost.empty()) break;
    const double prune = best_measured_.cost.empty() ? 0.0 : best_measured_.cost[representative_];
    const std::string outcome =
        try_indirect(with(best_.empty() ? defaults : best_, {{"Xgemm", xgemm}}, kAlwaysIndirect), prune);
    report(format_parameters(xgemm) + ": " + outcome);
  }
  if (best_measured_.cost.empty()) throw Error("no Xgemm parameter set works on " + info.device_name);

  // Stage 2: helper kernels (copy, pad, transpose of operands), one kernel's parameters at a time.
  if (options_.tune_helpers) {
    const std::vector<GemmParameters> helpers = helper_space(cpu_);
    begin_stage("helpers", helpers.size());
    for (const GemmParameters& change : helpers) {
      if (!may_continue(0.75)) break;
      const GemmParameters candidate = with(best_, change, kAlwaysIndirect);
      if (candidate == best_) continue;
      const std::string outcome = try_indirect(candidate, 0.0);
      std::string label;
      for (const auto& [kernel, values] : change)
        label += (label.empty() ? "" : ", ") + kernel + " " + format_parameters(values);
      report(label + ": " + outcome);
    }
  }
  const std::vector<double> indirect = best_measured_.cost;

  // Stage 3: the direct kernel (no helper kernels, no padding: wins on skinny shapes), timed from
  // the smallest m·n·k up while it still beats the indirect kernel. Objective: Σ min(direct, indirect).
  std::vector<std::size_t> by_size(shapes_.size());
  for (std::size_t i = 0; i < by_size.size(); ++i) by_size[i] = i;
  std::sort(by_size.begin(), by_size.end(), [&](std::size_t a, std::size_t b) {
    const GemmShape &x = shapes_[a].shape, &y = shapes_[b].shape;
    return x.m * x.n * x.k < y.m * y.n * y.k;
  });
  std::vector<double> direct(shapes_.size(), kInf);
  std::vector<ClblastParameters> direct_space_list = {best_.at("XgemmDirect")};
  if (options_.tune_direct)
    for (const ClblastParameters& p : direct_space(cpu_))
      if (direct_problem(p, info).empty() && p != best_.at("XgemmDirect")) direct_space_list.push_back(p);
  begin_stage("XgemmDirect", direct_space_list.size());
  double best_combined = kInf;
  bool slow_build = false;  // a candidate took a fifth of the time limit: builds are too slow here
  ClblastParameters best_direct = best_.at("XgemmDirect");
  for (const ClblastParameters& p : direct_space_list) {
    if (!may_continue(0.9) && std::isfinite(best_combined)) break;
    if (slow_build) break;
    ++candidates_;
    const double candidate_start = elapsed();
    std::vector<double> seconds(shapes_.size(), kInf);
    try {
      apply(with(best_, {{"XgemmDirect", p}}, kAlwaysDirect));
      const std::string small = verify_gemm_small_shapes(ctx_);
      if (!small.empty()) throw Error("wrong results: " + small);
      int losses = 0;
      for (std::size_t i : by_size) {
        const GemmTiming t = measure(i, 3);
        seconds[i] = cost(t);
        losses = seconds[i] > indirect[i] ? losses + 1 : 0;
        if (losses == 2) break;  // past the crossover: larger shapes favour the indirect kernel more
      }
    } catch (const std::exception& error) {
      ctx_.queue().finish();
      ++rejected_;
      ++stage_done_;
      report(format_parameters(p) + ": rejected: " + error.what());
      continue;
    }
    ++stage_done_;
    double combined = 0;
    for (std::size_t i = 0; i < shapes_.size(); ++i) combined += shapes_[i].count * std::min(seconds[i], indirect[i]);
    if (combined < best_combined) {
      best_combined = combined;
      best_direct = p;
      direct = seconds;
    }
    report(format_parameters(p) + ": " + rate(combined) + " GFLOP/s with the best threshold");
    slow_build = elapsed() - candidate_start > 0.2 * options_.time_limit_s;
  }
  best_["XgemmDirect"] = best_direct;

  // Stage 4: the threshold. CLBlast runs the direct kernel when m·n·k < T³; choose the cut in the
  // sorted sizes that minimises the total, placed at the geometric mean of its neighbours (so
  // another row count moves the shapes, not the decision, as long as it stays within the gap).
  begin_stage("threshold", 1);
  double best_cut = kInf;
  std::size_t threshold = kAlwaysIndirect;
  auto size_of = [&](std::size_t n) {
    const GemmShape& s = shapes_[by_size[n]].shape;
    return double(s.m) * double(s.n) * double(s.k);
  };
  for (std::size_t cut = 0; cut <= by_size.size(); ++cut) {
    double t = 0;
    for (std::size_t n = 0; n < by_size.size(); ++n)
      t += shapes_[by_size[n]].count * (n < cut ? direct[by_size[n]] : indirect[by_size[n]]);
    // Equal sizes cannot be split by a threshold.
    if (cut > 0 && cut < by_size.size() && size_of(cut - 1) == size_of(cut)) continue;
    if (!(t < best_cut)) continue;
    best_cut = t;
    if (cut == 0)
      threshold = kAlwaysIndirect;
    else if (cut == by_size.size())
      threshold = kAlwaysDirect;
    else
      threshold = static_cast<std::size_t>(std::ceil(std::cbrt(std::sqrt(size_of(cut - 1) * size_of(cut)))));
  }
  best_["GemmRoutine"]["XGEMM_MIN_INDIRECT_SIZE"] = threshold;
  // A direct kernel that never runs keeps CLBlast's defaults: its parameters only cost build time.
  if (threshold == kAlwaysIndirect) best_["XgemmDirect"] = defaults.at("XgemmDirect");
  stage_done_ = 1;
  report("XGEMM_MIN_INDIRECT_SIZE=" + std::to_string(threshold) + " (direct kernel below " + std::to_string(threshold) +
         "³ = m·n·k)");

  // Stage 5: nerfcl's CPU kernel (cl/gemm_cpu.h) against CLBlast as tuned above, per transpose
  // combination: the engine with the smaller total over that combination's shapes runs it.
  const GemmRouting routing = choose_engines();

  // Final: the chosen combination as the trainer will run it, and the defaults once more (the
  // better of each one's two measurements is reported, for the same reason as in try_indirect).
  begin_stage("final", 1);
  bool kept_defaults = false;  // then CLBlast's defaults run every GEMM
  std::optional<Measured> after = evaluate(best_, 0.0);
  if (!after) {
    report("the tuned set fails (" + failure_ + "): keeping CLBlast's defaults");
    kept_defaults = true;
    best_ = defaults;
    after = before;
  } else {
    // The defaults again only where the outcome could be in doubt (they are slow to time).
    set_gemm_routing(ctx_, GemmRouting{});
    const std::optional<Measured> again =
        total(after->cost) > 0.75 * total(before->cost) ? evaluate(defaults, 0.0) : std::nullopt;
    set_gemm_routing(ctx_, routing);
    if (again)
      for (std::size_t i = 0; i < shapes_.size(); ++i) {
        before->cost[i] = std::min(before->cost[i], again->cost[i]);
        before->wall[i] = std::min(before->wall[i], again->wall[i]);
      }
    const std::optional<Measured> tuned = evaluate(best_, 0.0);
    if (tuned)
      for (std::size_t i = 0; i < shapes_.size(); ++i) {
        after->cost[i] = std::min(after->cost[i], tuned->cost[i]);
        after->wall[i] = std::min(after->wall[i], tuned->wall[i]);
      }
    if (total(after->cost) > total(before->cost)) {
      report("the tuned set is not faster than CLBlast's defaults: keeping the defaults");
      kept_defaults = true;
      best_ = defaults;
      after = before;
    }
  }
  result.routing = kept_defaults ? GemmRouting{} : routing;
  set_gemm_routing(ctx_, result.routing);
  override_gemm_parameters(ctx_, best_);
  for (std::size_t i = 0; i < shapes_.size(); ++i)
    result.shapes.push_back(
        GemmShapeTiming{shapes_[i], before->wall[i], after->wall[i], before->cost[i], after->cost[i]});
  result.gflops_before = gflops(total(before->wall));
  result.gflops_after = gflops(total(after->wall));
  result.cost_gflops_before = gflops(total(before->cost));
  result.cost_gflops_after = gflops(total(after->cost));
  for (const auto& [kernel, values] : best_)
    if (values != defaults.at(kernel)) result.parameters[kernel] = values;
  result.candidates = candidates_;
  result.rejected = rejected_;
  result.tuning_seconds = elapsed();
  stage_done_ = 1;
  report("done: " + rate(total(before->wall)) + " -> " + rate(total(after->wall)) + " GFLOP/s (wall clock); " +
         (cpu_ ? "from CPU time " + rate(total(before->cost)) + " -> " + rate(total(after->cost)) + " GFLOP/s" : ""));
  return result;
}

}  // namespace

GemmTuning tune_gemm(Context& ctx, const GemmTuneOptions& options) {
  Search search(ctx, options);
  return search.run();
}

}  // namespace nerfcl
