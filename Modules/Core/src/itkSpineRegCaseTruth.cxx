/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkSpineRegCaseTruth.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegRigidPose.h"

#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>

namespace itk
{
namespace spinereg
{
namespace
{
using json = nlohmann::json;

json
toJSON(const RigidTransformType * t)
{
  json       j;
  const auto c = t->GetCenter();
  const auto tr = t->GetTranslation();
  const auto m = t->GetMatrix();
  const auto o = t->GetOffset();
  j["center"] = { c[0], c[1], c[2] };
  j["angles_rad"] = { t->GetAngleX(), t->GetAngleY(), t->GetAngleZ() };
  j["translation"] = { tr[0], tr[1], tr[2] };
  j["matrix"] = json::array();
  for (unsigned r = 0; r < 3; ++r)
  {
    for (unsigned k = 0; k < 3; ++k)
    {
      j["matrix"].push_back(m(r, k));
    }
  }
  j["offset"] = { o[0], o[1], o[2] };
  return j;
}

RigidTransformType::Pointer
fromJSON(const json & j, const std::string & where)
{
  auto get3 = [&](const char * key) {
    if (!j.contains(key) || !j.at(key).is_array() || j.at(key).size() != 3)
    {
      itkGenericExceptionMacro(<< where << ": \"" << key << "\" must be an array of 3 numbers");
    }
    std::array<double, 3> a{};
    for (unsigned k = 0; k < 3; ++k)
    {
      if (!j.at(key)[k].is_number())
      {
        itkGenericExceptionMacro(<< where << ": \"" << key << "\" must be an array of 3 numbers");
      }
      a[k] = j.at(key)[k].get<double>();
    }
    return a;
  };
  const auto                         c = get3("center");
  const auto                         a = get3("angles_rad");
  const auto                         t = get3("translation");
  RigidTransformType::InputPointType center;
  for (unsigned k = 0; k < 3; ++k)
  {
    center[k] = c[k];
  }
  return MakeRigidTransform(center, a[0], a[1], a[2], t[0], t[1], t[2]);
}
} // namespace

void
WriteCaseTruth(const std::string & fileName, const CaseTruth & truth)
{
  if (!truth.Global)
  {
    itkGenericExceptionMacro(<< "WriteCaseTruth: no global transform");
  }
  json j;
  j["format"] = "spinereg-truth-1";
  j["global"] = toJSON(truth.Global);
  j["vertebrae"] = json::object();
  j["names"] = json::object();
  for (const auto & [label, t] : truth.Vertebrae)
  {
    j["vertebrae"][std::to_string(label)] = toJSON(t);
    j["names"][std::to_string(label)] = VertebraName(label);
  }
  try
  {
    j["info"] = json::parse(truth.InfoJSON.empty() ? "{}" : truth.InfoJSON);
  }
  catch (const std::exception & e)
  {
    itkGenericExceptionMacro(<< "WriteCaseTruth: InfoJSON is not valid JSON: " << e.what());
  }
  WriteTextFileAtomic(fileName, j.dump(2) + "\n");
}

namespace
{
json
readTruthJSON(const std::string & fileName)
{
  std::ifstream in(fileName);
  if (!in)
  {
    itkGenericExceptionMacro(<< "cannot read truth file \"" << fileName << "\"");
  }
  json j;
  try
  {
    in >> j;
  }
  catch (const std::exception & e)
  {
    itkGenericExceptionMacro(<< "truth file \"" << fileName << "\" is not valid JSON: " << e.what());
  }
  return j;
}

/** A truth.json of ours (with "global"), already parsed. */
CaseTruth
truthFromJSON(const json & j, const std::string & fileName)
{
  if (!j.is_object() || !j.contains("global"))
  {
    itkGenericExceptionMacro(<< "truth file \"" << fileName << "\" has no \"global\" transform");
  }
  CaseTruth truth;
  truth.Global = fromJSON(j.at("global"), fileName + " (global)");
  if (j.contains("vertebrae"))
  {
    for (const auto & [key, value] : j.at("vertebrae").items())
    {
      int label = 0;
      try
      {
        label = std::stoi(key);
      }
      catch (...)
      {
        itkGenericExceptionMacro(<< "truth file \"" << fileName << "\": vertebra key \"" << key
                                 << "\" is not an integer label");
      }
      truth.Vertebrae[label] = fromJSON(value, fileName + " (vertebra " + key + ")");
    }
  }
  truth.InfoJSON = j.contains("info") ? j.at("info").dump() : "{}";
  return truth;
}
} // namespace

CaseTruth
ReadCaseTruth(const std::string & fileName)
{
  return truthFromJSON(readTruthJSON(fileName), fileName);
}

CaseTruth
ReadCaseTruthDirectory(const std::string & directory)
{
  namespace fs = std::filesystem;
  const fs::path dir(directory);
  const fs::path jsonFile = dir / "truth.json";
  const json     j = fs::is_regular_file(jsonFile) ? readTruthJSON(jsonFile.string()) : json();
  const bool     haveJSON = j.is_object();
  if (haveJSON && j.contains("global"))
  {
    return truthFromJSON(j, jsonFile.string());
  }
  const fs::path rigid = dir / "truth_rigid.tfm";
  if (!fs::is_regular_file(rigid))
  {
    itkGenericExceptionMacro(<< "case directory \"" << directory
                             << "\" has no truth: neither a spinereg truth.json nor truth_rigid.tfm");
  }
  CaseTruth truth;
  truth.Global = ReadRigidTransform(rigid.string());
  const std::regex vertebraFile("truth_vertebra_([0-9]+)\\.tfm");
  for (const auto & entry : fs::directory_iterator(dir))
  {
    std::smatch       m;
    const std::string name = entry.path().filename().string();
    if (entry.is_regular_file() && std::regex_match(name, m, vertebraFile))
    {
      truth.Vertebrae[std::stoi(m[1].str())] = ReadRigidTransform(entry.path().string());
    }
  }
  if (haveJSON && j.contains("us_levels"))
  {
    const auto & levels = j.at("us_levels");
    if (!levels.is_array())
    {
      itkGenericExceptionMacro(<< "truth file \"" << jsonFile.string()
                               << "\": \"us_levels\" must be an array of labels");
    }
    for (const auto & v : levels)
    {
      if (!v.is_number_integer())
      {
        itkGenericExceptionMacro(<< "truth file \"" << jsonFile.string()
                                 << "\": \"us_levels\" must be an array of labels");
      }
      truth.ScoredLabels.push_back(v.get<int>());
    }
  }
  return truth;
}

} // namespace spinereg
} // namespace itk
