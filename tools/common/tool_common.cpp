#include "tools/common/tool_common.hpp"

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <fstream>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>

namespace jaguar::tools {

int runMain(const char* program, const std::function<int()>& body) {
  try {
    return body();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s: error: %s\n", program, e.what());
    return 1;
  }
}

void requireCleanValidation(Context& context) {
  const size_t n = context.validationLog().count();
  if (context.validation() && n > 0)
    throw std::runtime_error("the Vulkan validation layer reported " + std::to_string(n) +
                             " message(s) (printed above)");
}

void printTable(const std::vector<std::vector<std::string>>& rows) {
  std::vector<size_t> width;
  for (const auto& r : rows)
    for (size_t c = 0; c < r.size(); ++c) {
      if (width.size() <= c) width.push_back(0);
      width[c] = std::max(width[c], r[c].size());
    }
  for (size_t i = 0; i < rows.size(); ++i) {
    std::string line;
    for (size_t c = 0; c < rows[i].size(); ++c) {
      std::string cell = rows[i][c];
      // Numbers right-aligned, text left-aligned.
      char* end = nullptr;
      std::strtod(cell.c_str(), &end);
      const bool numeric = !cell.empty() && end == cell.c_str() + cell.size();
      std::string pad(width[c] - cell.size(), ' ');
      line += (c ? "  " : "") + (numeric && i > 0 ? pad + cell : cell + pad);
    }
    while (!line.empty() && line.back() == ' ') line.pop_back();
    std::printf("%s\n", line.c_str());
    if (i == 0) {
      size_t total = 0;
      for (size_t w : width) total += w;
      std::printf("%s\n", std::string(total + 2 * (width.size() - 1), '-').c_str());
    }
  }
}

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const size_t m = v.size() / 2;
  return v.size() % 2 ? v[m] : 0.5 * (v[m - 1] + v[m]);
}

void writeJson(const std::string& path, const nlohmann::json& j) {
  std::ofstream f(path);
  f << j.dump(2) << "\n";
  if (!f) throw std::runtime_error("cannot write " + path);
}

std::string fixed(double value, int decimals) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, value);
  return buf;
}

std::string csvField(const std::string& s) {
  if (s.find_first_of(",\"\r\n") == std::string::npos) return s;
  std::string q = "\"";
  for (char c : s) q += c == '"' ? std::string("\"\"") : std::string(1, c);
  return q + "\"";
}

std::string describe(const DeviceInfo& d) {
  return d.name + ", " + deviceTypeName(d.type) + ", Vulkan " + versionString(d.api_version);
}

}  // namespace jaguar::tools
