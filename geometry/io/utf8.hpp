// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// File names are bytes (POSIX allows any but '/' and NUL), JSON text is UTF-8: a path goes into JSON
/// through valid_utf8(), which keeps valid UTF-8 as it is and replaces each byte that is not part of
/// a valid sequence by U+FFFD, so `--json` output stays valid JSON (nlohmann::json throws on invalid
/// UTF-8 when it dumps).
#include <string>
#include <string_view>

namespace slidemap::io {

/// True when `bytes` is valid UTF-8 (no overlong forms, no surrogates, nothing past U+10FFFF).
bool is_valid_utf8(std::string_view bytes);

/// `bytes` with every invalid byte replaced by U+FFFD (the replacement character, "\xEF\xBF\xBD").
std::string valid_utf8(std::string_view bytes);

}  // namespace slidemap::io
