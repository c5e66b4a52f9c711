// Checks JSON answers against the server's OpenAPI 3.0 document (host/web/openapi.json): the
// subset of schema objects the document uses ($ref, type, nullable, required, properties,
// additionalProperties, items, minItems, maxItems, enum, allOf).
#pragma once

#include <nlohmann/json.hpp>
#include <string>

namespace jaguar::test {

/// The first way `value` breaks `schema` (a path into the value and what), or "" when it conforms.
inline std::string schemaProblem(const nlohmann::json& doc, const nlohmann::json& schema,
                                 const nlohmann::json& value, const std::string& at = "$") {
  if (schema.contains("$ref")) {
    const std::string ref = schema["$ref"];
    return schemaProblem(doc, doc.at(nlohmann::json::json_pointer(ref.substr(1))), value, at);
  }
  if (value.is_null())
    return schema.value("nullable", false) ? "" : at + ": null where the schema allows none";
  if (schema.contains("allOf"))
    for (const auto& part : schema["allOf"])
      if (std::string p = schemaProblem(doc, part, value, at); !p.empty()) return p;
  if (schema.contains("type")) {
    const std::string type = schema["type"];
    const bool ok = type == "object"    ? value.is_object()
                    : type == "array"   ? value.is_array()
                    : type == "string"  ? value.is_string()
                    : type == "integer" ? value.is_number_integer()
                    : type == "number"  ? value.is_number()
                    : type == "boolean" ? value.is_boolean()
                                        : false;
    if (!ok) return at + ": " + value.type_name() + " where the schema says " + type;
  }
  if (schema.contains("enum") &&
      std::find(schema["enum"].begin(), schema["enum"].end(), value) == schema["enum"].end())
    return at + ": " + value.dump() + " is none of " + schema["enum"].dump();
  if (value.is_object()) {
    if (schema.contains("required"))
      for (const auto& key : schema["required"])
        if (!value.contains(key.get<std::string>())) return at + ": no " + key.get<std::string>();
    for (const auto& [key, v] : value.items()) {
      if (schema.contains("properties") && schema["properties"].contains(key)) {
        if (std::string p = schemaProblem(doc, schema["properties"][key], v, at + "." + key); !p.empty())
          return p;
      } else if (schema.contains("additionalProperties") && schema["additionalProperties"].is_object()) {
        if (std::string p = schemaProblem(doc, schema["additionalProperties"], v, at + "." + key); !p.empty())
          return p;
      } else if (schema.contains("properties")) {
        return at + ": " + key + " is not in the schema";
      }
    }
  }
  if (value.is_array()) {
    if (schema.contains("minItems") && value.size() < schema["minItems"].get<size_t>())
      return at + ": fewer than " + schema["minItems"].dump() + " items";
    if (schema.contains("maxItems") && value.size() > schema["maxItems"].get<size_t>())
      return at + ": more than " + schema["maxItems"].dump() + " items";
    if (schema.contains("items"))
      for (size_t i = 0; i < value.size(); ++i)
        if (std::string p = schemaProblem(doc, schema["items"], value[i], at + "[" + std::to_string(i) + "]");
            !p.empty())
          return p;
  }
  return "";
}

/// The problem of an answer `body` (JSON text) to `method` `path` (as the document names it,
/// e.g. "/v1/images/{id}") with `status`, or "".
inline std::string answerProblem(const nlohmann::json& doc, const std::string& path,
                                 const std::string& method, int status, const std::string& body) {
  const auto& paths = doc.at("paths");
  if (!paths.contains(path) || !paths[path].contains(method))
    return method + " " + path + " is not in the document";
  const auto& responses = paths[path][method]["responses"];
  const std::string code = std::to_string(status);
  if (!responses.contains(code)) return method + " " + path + ": status " + code + " is not in the document";
  nlohmann::json response = responses[code];
  if (response.contains("$ref"))
    response = doc.at(nlohmann::json::json_pointer(response["$ref"].get<std::string>().substr(1)));
  const nlohmann::json value = nlohmann::json::parse(body, nullptr, false);
  if (value.is_discarded()) return method + " " + path + " " + code + ": the body is not JSON";
  return schemaProblem(doc, response.at("content").at("application/json").at("schema"), value,
                       method + " " + path + " " + code);
}

}  // namespace jaguar::test
