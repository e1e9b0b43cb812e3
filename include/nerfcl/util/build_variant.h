// Which build this is. The lean build (-DNERFCL_LEAN=ON; the portable benchmark bundle, docs/bundle.md) has
// no OpenImageIO, OpenVDB, MPI or web viewer, reads and writes images through stb, and refuses the features
// it lacks with a message that names kFullBuild.
#pragma once

namespace nerfcl {

#ifdef NERFCL_LEAN
inline constexpr bool kLeanBuild = true;
#else
inline constexpr bool kLeanBuild = false;
#endif

inline constexpr const char* kFullBuild =
    "the full build (configure without -DNERFCL_LEAN=ON, as `bash .ci/setup` does into build/)";

}  // namespace nerfcl
