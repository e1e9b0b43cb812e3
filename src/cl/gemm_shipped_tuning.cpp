// The GEMM choice nerfcl ships for classes of devices (see gemm_tuning.h, shipped_gemm_tuning): CLBlast's
// parameters and the engine of each product, so a fresh machine's first run is not left at CLBlast's
// defaults before anyone runs `nerfcl tune`.
#include "nerfcl/cl/gemm_tuning.h"

namespace nerfcl {

std::optional<ShippedGemmTuning> shipped_gemm_tuning(const DeviceInfo& device, const std::string& clblast_version) {
  // PoCL's CPU device (pthread driver) with Debian 12's CLBlast 1.5.3. Measured by `nerfcl tune
  // --time-limit 150` on a 2-core AMD EPYC (AVX-512), twice on separate days, both times choosing this
  // set: the step's GEMMs (65 536 rows, seed network) 14.7 -> 95.7 GFLOP/s, 6.5x CLBlast's defaults.
  // The choice is the Xgemm tile every candidate above 95 GFLOP/s shared; the helpers and the direct
  // kernel stayed at their defaults (XGEMM_MIN_INDIRECT_SIZE 0: the indirect kernel at every size).
  // gemm_parameters_problem() still checks it against the device before it is applied.
  const bool pocl = device.platform_name.find("Portable Computing Language") != std::string::npos;
  if (!pocl || !device.is_cpu() || clblast_version != "1.5.3") return std::nullopt;
  ShippedGemmTuning shipped;
  shipped.device_class = "PoCL CPU devices (CLBlast 1.5.3)";
  shipped.measured_on = "pthread-skylake-avx512-AMD EPYC, 2 cores, PoCL 3.1";
  shipped.parameters = {
      {"GemmRoutine", {{"XGEMM_MIN_INDIRECT_SIZE", 0}}},
      {"Xgemm",
       {{"GEMMK", 1},
        {"KREG", 8},
        {"KWG", 1},
        {"KWI", 1},
        {"MDIMA", 4},
        {"MDIMC", 4},
        {"MWG", 64},
        {"NDIMB", 8},
        {"NDIMC", 8},
        {"NWG", 64},
        {"SA", 0},
        {"SB", 0},
        {"STRM", 0},
        {"STRN", 0},
        {"VWM", 16},
        {"VWN", 8}}},
  };
  // nerfcl's own kernel (cl/gemm_cpu.h) runs every transpose combination: `nerfcl bench gemm` on the same
  // machine (the seed network's step at 65 536 rows, two runs) 312–323 GFLOP/s step-weighted through it
  // against 89–113 through CLBlast with the parameters above (OpenBLAS, unrestricted: 247–271); it is
  // faster than CLBlast on every shape, behind OpenBLAS only on the n = 1 and n = 3 forward heads.
  // The default preset's step (`bench step --model`, hash grid, 64-wide MLP) 1.34–1.47x faster.
  shipped.routing = GemmRouting::all(GemmEngine::Nerfcl);
  return shipped;
}

}  // namespace nerfcl
