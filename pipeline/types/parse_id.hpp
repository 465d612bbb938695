#pragma once
// A BOP id (scene, image, object) written as text: a JSON key such as "12"
// or a CSV field. The whole text must be the number, so "1.5" and "3a" are
// no ids (std::stoi alone would read them as 1 and 3).
#include <stdexcept>
#include <string>

namespace binpick {

// The id, or -1 when `text` is not a whole non-negative int.
inline int parse_id(const std::string& text) {
  size_t used = 0;
  int id = -1;
  try {
    id = std::stoi(text, &used);
  } catch (const std::exception&) {
    return -1;
  }
  return used == text.size() && id >= 0 ? id : -1;
}

}  // namespace binpick
