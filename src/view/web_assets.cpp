// The page's files, embedded at build time (src/view/files.cmake turns each into a raw-string include).

#include "nerfcl/view/web_server.h"

namespace nerfcl {
namespace {
const char kIndexHtml[] =
#include "index_html.inc"
    ;
const char kViewerJs[] =
#include "viewer_js.inc"
    ;
}  // namespace

const WebAsset* find_web_asset(const std::string& path) {
  static const WebAsset index{"text/html; charset=utf-8", kIndexHtml};
  static const WebAsset script{"text/javascript; charset=utf-8", kViewerJs};
  if (path == "/" || path == "/index.html") return &index;
  if (path == "/viewer.js") return &script;
  return nullptr;
}

}  // namespace nerfcl
