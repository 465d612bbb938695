#pragma once
// A BOP id (scene, image, object) written as text: a JSON key such as "12"
// or a CSV field. The whole text must be the number, so "1.5" and "3a" are
// no ids (std::stoi alone would read them as 1 and 3).
#include <cctype>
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

// A whole number's text with its leading zeros dropped: "010" -> "10",
// "-007" -> "-7", "00" -> "0"; hex ("0x10") and other text are kept.
// yaml-cpp and CLI11 read a leading 0 as octal (010 was 8, and 08 could not
// be read), where YAML 1.2 and anyone who pads a seed or a count read ten.
inline std::string without_leading_zeros(const std::string& text) {
  const size_t sign = !text.empty() && (text[0] == '+' || text[0] == '-') ? 1 : 0;
  size_t first = sign;
  while (first + 1 < text.size() && text[first] == '0' && std::isdigit(static_cast<unsigned char>(text[first + 1])))
    ++first;
  return text.substr(0, sign) + text.substr(first);
}

}  // namespace binpick
