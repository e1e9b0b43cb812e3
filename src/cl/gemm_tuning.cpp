// CLBlast GEMM parameters (read, override, restore), the network's GEMM list, the per-device tuning
// cache file and apply_gemm_tuning().
#include "nerfcl/cl/gemm_tuning.h"

#include <clblast.h>
#include <unistd.h>

#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <mutex>
#include <sstream>

namespace nerfcl {

// ---------------------------------------------------------------------------------------------
// CLBlast parameters

const std::vector<std::string>& gemm_parameter_kernels() {
  static const std::vector<std::string> kernels = {"Xgemm", "XgemmDirect", "GemmRoutine", "Copy",
                                                   "Pad",   "Transpose",   "Padtranspose"};
  return kernels;
}

namespace {

std::mutex& defaults_mutex() {
  static std::mutex mutex;
  return mutex;
}
std::map<cl_device_id, GemmParameters>& captured_defaults() {
  static std::map<cl_device_id, GemmParameters> map;
  return map;
}

ClblastParameters retrieve(cl_device_id device, const std::string& kernel) {
  std::unordered_map<std::string, std::size_t> values;
  const clblast::StatusCode status = clblast::RetrieveParameters(device, kernel, clblast::Precision::kSingle, values);
  if (status != clblast::StatusCode::kSuccess)
    throw Error("clblast::RetrieveParameters(" + kernel + ") failed with status " +
                std::to_string(static_cast<int>(status)));
  return ClblastParameters(values.begin(), values.end());
}

}  // namespace

GemmParameters current_gemm_parameters(const Context& ctx) {
  GemmParameters all;
  for (const std::string& kernel : gemm_parameter_kernels()) all[kernel] = retrieve(ctx.info().device, kernel);
  return all;
}

GemmParameters default_gemm_parameters(const Context& ctx) {
  std::lock_guard<std::mutex> lock(defaults_mutex());
  auto it = captured_defaults().find(ctx.info().device);
  if (it == captured_defaults().end())
    it = captured_defaults().emplace(ctx.info().device, current_gemm_parameters(ctx)).first;
  return it->second;
}

void override_gemm_parameters(const Context& ctx, const GemmParameters& parameters) {
  default_gemm_parameters(ctx);  // captures the database values before the first change
  for (const auto& [kernel, values] : parameters) {
    ClblastParameters merged = retrieve(ctx.info().device, kernel);
    for (const auto& [name, value] : values) {
      if (merged.find(name) == merged.end())
        throw Error("CLBlast " + clblast_version_string() + " has no parameter '" + name + "' in kernel '" + kernel +
                    "' (it expects " + format_parameters(merged) + ")");
      merged[name] = value;
    }
    const std::unordered_map<std::string, std::size_t> raw(merged.begin(), merged.end());
    const clblast::StatusCode status =
        clblast::OverrideParameters(ctx.info().device, kernel, clblast::Precision::kSingle, raw);
    if (status != clblast::StatusCode::kSuccess)
      throw Error("clblast::OverrideParameters(" + kernel + ", " + format_parameters(merged) + ") failed with status " +
                  std::to_string(static_cast<int>(status)));
  }
  // gemm() remembers CLBlast's temporary-buffer size per shape; new parameters change those sizes
  // (and whether a shape takes the direct kernel, which needs none), so it must ask again.
  gemm_release_workspace(ctx);
}

void restore_default_gemm_parameters(const Context& ctx) {
  override_gemm_parameters(ctx, default_gemm_parameters(ctx));
}

GemmParameterGuard::GemmParameterGuard(const Context& ctx) : ctx_(ctx) {
  default_gemm_parameters(ctx);
  saved_ = current_gemm_parameters(ctx);
  saved_routing_ = gemm_routing(ctx);
}

GemmParameterGuard::~GemmParameterGuard() {
  try {
    set_gemm_routing(ctx_, saved_routing_);
    override_gemm_parameters(ctx_, saved_);
  } catch (const std::exception& error) {
    std::cerr << "nerfcl: warning: could not restore CLBlast's GEMM parameters: " << error.what() << "\n";
  }
}

namespace {
const char* combination_name(bool ta, bool tb) {
  static const char* names[2][2] = {{"A B", "A B^T"}, {"A^T B", "A^T B^T"}};
  return names[ta][tb];
}
}  // namespace

nlohmann::json routing_to_json(const GemmRouting& routing) {
  nlohmann::json json = nlohmann::json::object();
  for (int ta = 0; ta < 2; ++ta)
    for (int tb = 0; tb < 2; ++tb) json[combination_name(ta, tb)] = gemm_engine_name(routing.at(ta, tb));
  return json;
}

GemmRouting routing_from_json(const nlohmann::json& json) {
  require(json.is_object(), "'engines' must be an object of transpose combination -> clblast | nerfcl");
  GemmRouting routing;
  for (const auto& [name, engine] : json.items()) {
    bool known = false;
    for (int ta = 0; ta < 2; ++ta)
      for (int tb = 0; tb < 2; ++tb)
        if (name == combination_name(ta, tb)) {
          require(engine.is_string(), "engine of '" + name + "' must be a string");
          routing.engine[ta][tb] = parse_gemm_engine(engine.get<std::string>());
          known = true;
        }
    require(known, "unknown transpose combination '" + name + "' (expected A B, A B^T, A^T B or A^T B^T)");
  }
  return routing;
}

std::string format_parameters(const ClblastParameters& parameters) {
  std::string out;
  for (const auto& [name, value] : parameters) out += (out.empty() ? "" : " ") + name + "=" + std::to_string(value);
  return out;
}

std::string clblast_version_string() {
  return std::to_string(CLBLAST_VERSION_MAJOR) + "." + std::to_string(CLBLAST_VERSION_MINOR) + "." +
         std::to_string(CLBLAST_VERSION_PATCH);
}

std::string utc_timestamp() {
  const std::time_t now = std::time(nullptr);
  std::tm utc{};
  gmtime_r(&now, &utc);
  char text[32];
  std::strftime(text, sizeof(text), "%Y-%m-%dT%H:%M:%SZ", &utc);
  return text;
}

// ---------------------------------------------------------------------------------------------
// The network's GEMMs

std::vector<GemmShape> vanilla_gemm_calls(std::size_t rows) {
  // Layers in NerfMlp order: input blocks (width, whether it is another layer's output, which
  // backward differentiates) and output width.
  struct Layer {
    std::vector<std::pair<std::size_t, bool>> inputs;
    std::size_t out;
  };
  const std::size_t pos = 63, dir = 27, width = 256, view = 128;
  std::vector<Layer> layers;
  layers.push_back({{{pos, false}}, width});  // trunk 0
  for (int i = 1; i < 8; ++i)
    layers.push_back(i == 5 ? Layer{{{pos, false}, {width, true}}, width}  // [gamma(x), h4]
                            : Layer{{{width, true}}, width});
  layers.push_back({{{width, true}}, 1});                   // sigma
  layers.push_back({{{width, true}}, width});               // feature
  layers.push_back({{{width, true}, {dir, false}}, view});  // view: [feature, gamma(d)]
  layers.push_back({{{view, true}}, 3});                    // rgb

  std::vector<GemmShape> calls;
  // Forward: Y [rows, out] = X_j [rows, in_j] · W_j^T, one GEMM per input block.
  for (const Layer& layer : layers)
    for (const auto& [in, is_layer] : layer.inputs) calls.push_back(GemmShape{rows, layer.out, in, false, true});
  // Backward in reverse layer order: dW_j [out, in_j] = dY^T · X_j, then dX_j = dY · W_j for inputs
  // that are layer outputs.
  for (auto it = layers.rbegin(); it != layers.rend(); ++it) {
    for (const auto& [in, is_layer] : it->inputs) calls.push_back(GemmShape{it->out, in, rows, true, false});
    for (const auto& [in, is_layer] : it->inputs)
      if (is_layer) calls.push_back(GemmShape{rows, in, it->out, false, false});
  }
  return calls;
}

std::vector<WeightedGemmShape> count_gemm_shapes(const std::vector<GemmShape>& calls) {
  std::vector<WeightedGemmShape> shapes;
  for (const GemmShape& call : calls) {
    bool found = false;
    for (WeightedGemmShape& s : shapes)
      if (s.shape == call) {
        s.count += 1.0;
        found = true;
      }
    if (!found) shapes.push_back(WeightedGemmShape{call, 1.0});
  }
  return shapes;
}

// ---------------------------------------------------------------------------------------------
// Records and the cache file

namespace {
constexpr const char* kFileFormat = "nerfcl-gemm-tuning";
constexpr int kFileVersion = 1;

nlohmann::json shape_json(const GemmShape& s) {
  return {{"m", s.m}, {"n", s.n}, {"k", s.k}, {"trans_a", s.trans_a}, {"trans_b", s.trans_b}};
}
GemmShape shape_from_json(const nlohmann::json& j) {
  return GemmShape{j.at("m").get<std::size_t>(), j.at("n").get<std::size_t>(), j.at("k").get<std::size_t>(),
                   j.at("trans_a").get<bool>(), j.at("trans_b").get<bool>()};
}
}  // namespace

nlohmann::json GemmTuning::to_json() const {
  nlohmann::json kernels = nlohmann::json::object();
  for (const auto& [kernel, values] : parameters) kernels[kernel] = nlohmann::json(values);
  nlohmann::json shape_list = nlohmann::json::array();
  for (const GemmShapeTiming& t : shapes) {
    nlohmann::json j = shape_json(t.shape.shape);
    j["count"] = t.shape.count;
    j["gflops_before"] = t.seconds_before > 0 ? t.shape.shape.flops() / t.seconds_before * 1e-9 : 0.0;
    j["gflops_after"] = t.seconds_after > 0 ? t.shape.shape.flops() / t.seconds_after * 1e-9 : 0.0;
    j["seconds_before"] = t.seconds_before;
    j["seconds_after"] = t.seconds_after;
    j["cost_seconds_before"] = t.cost_before;
    j["cost_seconds_after"] = t.cost_after;
    shape_list.push_back(j);
  }
  return {{"device_key", device_key},
          {"device", device_name},
          {"platform", platform},
          {"driver", driver},
          {"clblast", clblast_version},
          {"date", date},
          {"rows", rows},
          {"tuning_seconds", tuning_seconds},
          {"gflops_before", gflops_before},
          {"gflops_after", gflops_after},
          {"cost_gflops_before", cost_gflops_before},
          {"cost_gflops_after", cost_gflops_after},
          {"candidates", candidates},
          {"rejected", rejected},
          {"parameters", kernels},
          {"engines", routing_to_json(routing)},
          {"shapes", shape_list}};
}

GemmTuning GemmTuning::from_json(const nlohmann::json& json) {
  try {
    require(json.is_object(), "a tuning record must be a JSON object");
    GemmTuning t;
    t.device_key = json.at("device_key").get<std::string>();
    t.device_name = json.value("device", "");
    t.platform = json.value("platform", "");
    t.driver = json.value("driver", "");
    t.clblast_version = json.at("clblast").get<std::string>();
    t.date = json.value("date", "");
    t.rows = json.value("rows", std::size_t{0});
    t.tuning_seconds = json.value("tuning_seconds", 0.0);
    t.gflops_before = json.value("gflops_before", 0.0);
    t.gflops_after = json.value("gflops_after", 0.0);
    t.cost_gflops_before = json.value("cost_gflops_before", 0.0);
    t.cost_gflops_after = json.value("cost_gflops_after", 0.0);
    t.candidates = json.value("candidates", std::size_t{0});
    t.rejected = json.value("rejected", std::size_t{0});
    const nlohmann::json& kernels = json.at("parameters");
    require(kernels.is_object(), "'parameters' must be an object of kernel -> {name: value}");
    for (const auto& [kernel, values] : kernels.items()) {
      require(values.is_object(), "parameters of kernel '" + kernel + "' must be an object");
      for (const auto& [name, value] : values.items()) {
        require(value.is_number_unsigned(), "parameter " + kernel + "." + name + " must be a non-negative integer");
        t.parameters[kernel][name] = value.get<std::size_t>();
      }
    }
    if (json.contains("engines")) t.routing = routing_from_json(json.at("engines"));
    if (json.contains("shapes"))
      for (const nlohmann::json& j : json.at("shapes")) {
        GemmShapeTiming s;
        s.shape.shape = shape_from_json(j);
        s.shape.count = j.value("count", 1.0);
        s.seconds_before = j.value("seconds_before", 0.0);
        s.seconds_after = j.value("seconds_after", 0.0);
        s.cost_before = j.value("cost_seconds_before", 0.0);
        s.cost_after = j.value("cost_seconds_after", 0.0);
        t.shapes.push_back(s);
      }
    return t;
  } catch (const nlohmann::json::exception& error) {
    throw Error(std::string("bad GEMM tuning record: ") + error.what());
  }
}

std::string gemm_tuning_path() {
  if (const char* file = std::getenv(kTuningFileEnvVar); file && *file) return file;
  // XDG Base Directory: $XDG_CACHE_HOME when set to an absolute path, else ~/.cache.
  if (const char* xdg = std::getenv("XDG_CACHE_HOME"); xdg && xdg[0] == '/')
    return std::string(xdg) + "/nerfcl/gemm_tuning.json";
  if (const char* home = std::getenv("HOME"); home && *home)
    return std::string(home) + "/.cache/nerfcl/gemm_tuning.json";
  throw Error(std::string("no folder for the GEMM tuning cache: set $") + kTuningFileEnvVar +
              ", $XDG_CACHE_HOME or $HOME");
}

std::map<std::string, GemmTuning> read_gemm_tuning_file(const std::string& path) {
  std::map<std::string, GemmTuning> records;
  std::ifstream in(path);
  if (!in) {
    std::error_code ec;
    if (!std::filesystem::exists(path, ec)) return records;
    throw Error("cannot read GEMM tuning file " + path);
  }
  nlohmann::json json;
  try {
    json = nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& error) {
    throw Error("GEMM tuning file " + path + " is not valid JSON: " + error.what());
  }
  try {
    require(json.is_object() && json.value("format", "") == kFileFormat,
            "it is not a " + std::string(kFileFormat) + " file");
    require(json.value("version", 0) == kFileVersion, "it has format version " +
                                                          json.value("version", nlohmann::json()).dump() +
                                                          ", expected " + std::to_string(kFileVersion));
    const nlohmann::json& devices = json.at("devices");
    require(devices.is_object(), "'devices' must be an object");
    for (const auto& [key, record] : devices.items()) {
      GemmTuning t = GemmTuning::from_json(record);
      require(t.device_key == key, "record '" + key + "' names device '" + t.device_key + "'");
      records.emplace(key, std::move(t));
    }
  } catch (const std::exception& error) {
    throw Error("GEMM tuning file " + path + " is corrupt: " + error.what());
  }
  return records;
}

void write_gemm_tuning_file(const std::string& path, const std::map<std::string, GemmTuning>& records) {
  nlohmann::json devices = nlohmann::json::object();
  for (const auto& [key, record] : records) devices[key] = record.to_json();
  const nlohmann::json json = {{"format", kFileFormat}, {"version", kFileVersion}, {"devices", devices}};
  const std::filesystem::path target(path);
  std::error_code ec;
  if (target.has_parent_path()) std::filesystem::create_directories(target.parent_path(), ec);
  if (ec) throw Error("cannot create folder " + target.parent_path().string() + ": " + ec.message());
  // Same folder, so the rename is atomic and readers see the old file or the new one.
  const std::string temporary = path + ".tmp." + std::to_string(getpid());
  {
    std::ofstream out(temporary, std::ios::trunc);
    out << json.dump(2) << "\n";
    out.close();
    if (!out) {
      std::filesystem::remove(temporary, ec);
      throw Error("cannot write GEMM tuning file " + temporary);
    }
  }
  std::filesystem::rename(temporary, target, ec);
  if (ec) {
    std::filesystem::remove(temporary, ec);
    throw Error("cannot rename " + temporary + " to " + path + ": " + ec.message());
  }
}

void save_gemm_tuning(const GemmTuning& tuning, const std::string& path) {
  std::map<std::string, GemmTuning> records;
  try {
    records = read_gemm_tuning_file(path);
  } catch (const Error& error) {
    std::cerr << "nerfcl: warning: overwriting an unreadable tuning file (" << error.what() << ")\n";
  }
  records[tuning.device_key] = tuning;
  write_gemm_tuning_file(path, records);
}

bool remove_gemm_tuning(const std::string& device_key, const std::string& path) {
  std::map<std::string, GemmTuning> records = read_gemm_tuning_file(path);
  if (records.erase(device_key) == 0) return false;
  write_gemm_tuning_file(path, records);
  return true;
}

std::optional<GemmTuning> find_gemm_tuning(const DeviceInfo& device, const std::string& path) {
  const std::map<std::string, GemmTuning> records = read_gemm_tuning_file(path);
  auto it = records.find(device.cache_key());
  if (it == records.end()) return std::nullopt;
  return it->second;
}

// ---------------------------------------------------------------------------------------------
// Applying

namespace {
// Applies `parameters` (the kernels that differ from CLBlast's defaults) over the defaults, after
// checking every name and CLBlast's constraints (a hand-edited file must not crash a run). Returns ""
// when applied, else the problem (and the device keeps its defaults).
std::string apply_over_defaults(Context& ctx, const GemmParameters& parameters) {
  GemmParameters merged = default_gemm_parameters(ctx);
  std::string problem;
  for (const auto& [kernel, values] : parameters) {
    auto it = merged.find(kernel);
    if (it == merged.end()) return "unknown CLBlast kernel '" + kernel + "'";
    for (const auto& [name, value] : values) {
      if (it->second.find(name) == it->second.end()) return "unknown parameter " + kernel + "." + name;
      it->second[name] = value;
    }
  }
  problem = gemm_parameters_problem(merged, ctx.info());
  if (!problem.empty()) return problem;
  try {
    override_gemm_parameters(ctx, merged);
  } catch (const Error& error) {
    restore_default_gemm_parameters(ctx);
    return error.what();
  }
  return "";
}
}  // namespace

GemmTuningStatus apply_gemm_tuning(Context& ctx, std::ostream* log) {
  // The hint is printed once per process, however many contexts are opened.
  static std::once_flag hint_once;
  auto hint = [&](const std::string& line) {
    if (log) std::call_once(hint_once, [&] { *log << line << "\n"; });
  };
  // Whatever was applied before, the device ends up as the file says: its record or the defaults.
  auto keep_defaults = [&](GemmTuningStatus status) {
    restore_default_gemm_parameters(ctx);
    set_gemm_routing(ctx, GemmRouting{});
    return status;
  };
  std::string path;
  std::optional<GemmTuning> record;
  try {
    path = gemm_tuning_path();
    record = find_gemm_tuning(ctx.info(), path);
  } catch (const Error& error) {
    if (log) *log << "nerfcl: warning: ignoring GEMM tuning: " << error.what() << "\n";
    return keep_defaults(GemmTuningStatus::Corrupt);
  }
  if (!record) {
    const std::optional<ShippedGemmTuning> shipped = shipped_gemm_tuning(ctx.info(), clblast_version_string());
    if (shipped && apply_over_defaults(ctx, shipped->parameters).empty()) {
      set_gemm_routing(ctx, shipped->routing);
      hint("nerfcl: GEMMs on '" + ctx.info().device_name + "' use nerfcl's shipped choice for " +
           shipped->device_class + " (engines " + shipped->routing.to_string() + "; measured on " +
           shipped->measured_on + "); `nerfcl tune` (about 4 minutes) tunes this device itself");
      return GemmTuningStatus::Shipped;
    }
    hint("nerfcl: GEMMs on '" + ctx.info().device_name + "' use CLBlast's default parameters; run `nerfcl tune` once " +
         "to tune them for this device (often several times faster)");
    return keep_defaults(GemmTuningStatus::Untuned);
  }
  if (record->clblast_version != clblast_version_string()) {
    hint("nerfcl: the GEMM tuning for '" + ctx.info().device_name + "' was made with CLBlast " +
         record->clblast_version + ", this is " + clblast_version_string() + "; run `nerfcl tune` again");
    return keep_defaults(GemmTuningStatus::VersionMismatch);
  }
  const std::string problem = apply_over_defaults(ctx, record->parameters);
  if (!problem.empty()) {
    if (log) *log << "nerfcl: warning: ignoring the GEMM tuning in " << path << ": " << problem << "\n";
    return keep_defaults(GemmTuningStatus::Corrupt);
  }
  set_gemm_routing(ctx, record->routing);
  return GemmTuningStatus::Applied;
}

GemmTuningStatus apply_gemm_tuning(Context& ctx) { return apply_gemm_tuning(ctx, &std::cerr); }

}  // namespace nerfcl
