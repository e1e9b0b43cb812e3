// Device opening and ranks shared by train, eval, render and bench.
#include "session.h"

#include <cstdlib>
#include <iostream>

#include "nerfcl/cl/device.h"
#include "nerfcl/cl/gemm_tuning.h"
#include "nerfcl/distributed/mpi_communicator.h"
#include "quality_study.h"

namespace nerfcl::app {
namespace {
std::unique_ptr<Communicator>& ranks_slot() {
  static std::unique_ptr<Communicator> ranks;
  return ranks;
}

void print_device(const Context& ctx, const std::string& prefix) {
  std::cerr << prefix << "device: [" << ctx.info().index << "] " << ctx.info().device_name << " ("
            << ctx.info().platform_name << ", driver " << ctx.info().driver_version << ")\n";
}
}  // namespace

std::unique_ptr<Context> open_device(const std::string& selector) {
  auto ctx = Context::open(selector);
  print_device(*ctx, "");
  apply_gemm_tuning(*ctx);  // the device's saved CLBlast parameters, or a one-line hint
  return ctx;
}

Communicator& process_ranks() {
  auto& ranks = ranks_slot();
  if (!ranks) ranks = make_process_communicator(nullptr, nullptr);
  return *ranks;
}

void end_ranks_on_error(int exit_code) {
  auto& ranks = ranks_slot();
  if (ranks && ranks->size() > 1) {
    std::cerr.flush();
    ranks->abort_all(exit_code);
  }
}

std::unique_ptr<Context> open_rank_device(const std::string& selector, Communicator& comm) {
  if (comm.size() == 1) return open_device(selector);
  const int rank = comm.rank();
  std::string chosen = selector.empty() && std::getenv(kDeviceEnvVar) ? std::getenv(kDeviceEnvVar) : selector;
  if (chosen.find(',') != std::string::npos) {
    const std::vector<std::string> list = split_list(chosen, "--device");
    if (static_cast<int>(list.size()) < comm.size())
      throw Error("--device lists " + std::to_string(list.size()) + " devices for " + std::to_string(comm.size()) +
                  " ranks: give one per rank");
    chosen = list[static_cast<std::size_t>(rank)];
  } else if (chosen.empty()) {
    std::vector<int> gpus, cpus;
    for (const DeviceInfo& device : list_devices()) (device.is_gpu() ? gpus : cpus).push_back(device.index);
    if (gpus.empty() && cpus.empty()) throw Error("no OpenCL device for rank " + std::to_string(rank));
    const int index = rank < static_cast<int>(gpus.size()) ? gpus[static_cast<std::size_t>(rank)]
                      : !cpus.empty()                      ? cpus.front()
                                                           : gpus[static_cast<std::size_t>(rank) % gpus.size()];
    chosen = std::to_string(index);
  }
  auto ctx = Context::open(chosen);
  print_device(*ctx, "rank " + std::to_string(rank) + " ");
  apply_gemm_tuning(*ctx, comm.writer() ? &std::cerr : nullptr);  // the tuning hint once, not once per rank
  return ctx;
}

}  // namespace nerfcl::app
