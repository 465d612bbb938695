#pragma once
// Errors for bad input and I/O. Every message says what is wrong, where
// (file, key path, line) and what to do. Algorithms report diagnostics in
// their result structs instead of throwing.
#include <stdexcept>
#include <string>

namespace binpick {

class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// "WHERE: WHAT. FIX" in one line.
inline Error make_error(const std::string& where, const std::string& what, const std::string& fix) {
  std::string msg = where.empty() ? what : where + ": " + what;
  if (!fix.empty()) msg += ". " + fix;
  return Error(msg);
}

}  // namespace binpick
