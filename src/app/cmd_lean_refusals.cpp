// The lean build's (-DNERFCL_LEAN=ON) stand-ins for the commands it does not have: each refuses with what it
// would need and which build provides it, so `nerfcl view` in a benchmark bundle says why instead of
// "unknown command". Listed only in the lean build, in place of cmd_view, cmd_mesh, cmd_render, bench_view
// and bench_scale.
#include <string>

#include "bench_registry.h"
#include "command.h"
#include "nerfcl/util/build_variant.h"
#include "nerfcl/util/error.h"

namespace {

// A command body that refuses: argv[0] names the command ("nerfcl view", "nerfcl bench scale").
nerfcl::app::CommandFn refusal(const std::string& needs) {
  return [needs](int, char** argv) -> int {
    throw nerfcl::Error(std::string("`") + argv[0] + "` needs " + needs + ", which this lean build leaves out; " +
                        "it is in " + nerfcl::kFullBuild);
  };
}

const nerfcl::app::CommandRegistrar view("view", "(full build only) the browser viewer",
                                         refusal("the web viewer (cpp-httplib)"));
const nerfcl::app::CommandRegistrar mesh("mesh", "(full build only) a trained model's surface as a mesh",
                                         refusal("OpenVDB's volume-to-mesh"));
const nerfcl::app::CommandRegistrar render("render", "(full build only) views, orbits, EXR depth and GIFs",
                                           refusal("OpenImageIO (EXR depth maps, animated GIFs)"));
const nerfcl::app::BenchRegistrar view_bench("view", "(full build only) the browser viewer's frames per second",
                                             refusal("the web viewer (cpp-httplib)"));
const nerfcl::app::BenchRegistrar scale_bench("scale", "(full build only) data-parallel steps/s over MPI ranks",
                                              refusal("MPI (mpirun, Open MPI)"));

}  // namespace
