// OpenCL status checking: every CL call goes through NERFCL_CL_CHECK, which throws nerfcl::Error
// naming the call, the CL_* code and file:line.
#pragma once

#include <CL/cl.h>

#include <string>

#include "nerfcl/util/error.h"

namespace nerfcl {

// Returns the symbolic name of an OpenCL status code ("CL_OUT_OF_RESOURCES"), or "CL_UNKNOWN(<n>)".
std::string cl_status_name(cl_int status);

// Throws Error("<call> failed with <CL_NAME> at <file>:<line>[: context]") unless status == CL_SUCCESS.
void cl_check(cl_int status, const char* call, const char* file, int line, const std::string& context = "");

}  // namespace nerfcl

#define NERFCL_CL_CHECK(call) ::nerfcl::cl_check((call), #call, __FILE__, __LINE__)
#define NERFCL_CL_CHECK_CTX(call, context) ::nerfcl::cl_check((call), #call, __FILE__, __LINE__, (context))
