/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkSpineRegPhantomCase.h"

#include "itkSpinePhantomGenerator.h"
#include "itkSpineRegCaseTruth.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegRigidPose.h"
#include "itkRegionOfInterestImageFilter.h"
#include "itkXRayAcquisitionSimulator.h"
#include "itkMultiThreaderBase.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <map>
#include <array>
#include <random>
#include <vector>

namespace itk
{
namespace spinereg
{
namespace
{
constexpr double kDeg = 3.14159265358979323846 / 180.0;

void
CheckOption(bool ok, const std::string & what)
{
  if (!ok)
  {
    itkGenericExceptionMacro(<< "phantom: " << what);
  }
}

// A sub-region as an image of its own, in the same physical frame.
template <typename TImage>
typename TImage::Pointer
ExtractRegion(const TImage * image, const typename TImage::RegionType & region)
{
  auto roi = RegionOfInterestImageFilter<TImage, TImage>::New();
  roi->SetInput(image);
  roi->SetRegionOfInterest(region);
  roi->Update();
  typename TImage::Pointer out = roi->GetOutput();
  out->DisconnectPipeline();
  return out;
}

// Crops the CT and labels (same grid) to the labelled voxels' index box grown
// by marginMM on the two axes of smallest extent (across the spine); the
// spine's axis (the largest extent) is kept whole. Physical coordinates are
// unchanged (the origin moves with the region), so the truth stays valid.
void
CropToSpine(CTImageType::ConstPointer & ct, LabelImageType::ConstPointer & labels, double marginMM)
{
  const auto info = ComputeLabelInfo(labels);
  if (info.empty())
  {
    itkGenericExceptionMacro(<< "phantom: no labelled vertebra to crop the CT to");
  }
  Index<3> lo = info.front().LowerIndex, hi = info.front().UpperIndex;
  for (const auto & l : info)
  {
    for (unsigned d = 0; d < 3; ++d)
    {
      lo[d] = std::min(lo[d], l.LowerIndex[d]);
      hi[d] = std::max(hi[d], l.UpperIndex[d]);
    }
  }
  const auto   size = ct->GetBufferedRegion().GetSize();
  const auto & spacing = ct->GetSpacing();
  unsigned     longest = 0;
  for (unsigned d = 1; d < 3; ++d)
  {
    if ((hi[d] - lo[d]) * spacing[d] > (hi[longest] - lo[longest]) * spacing[longest])
    {
      longest = d;
    }
  }
  ImageRegion<3> region;
  for (unsigned d = 0; d < 3; ++d)
  {
    const auto grow = d == longest ? 0 : static_cast<IndexValueType>(std::ceil(marginMM / spacing[d]));
    const auto a = d == longest ? IndexValueType{ 0 } : std::max<IndexValueType>(0, lo[d] - grow);
    const auto b = d == longest ? static_cast<IndexValueType>(size[d]) - 1
                                : std::min<IndexValueType>(static_cast<IndexValueType>(size[d]) - 1, hi[d] + grow);
    region.SetIndex(d, a);
    region.SetSize(d, static_cast<SizeValueType>(b - a + 1));
  }
  ct = ExtractRegion<CTImageType>(ct, region);
  labels = ExtractRegion<LabelImageType>(labels, region);
}

void
Report(const PhantomCaseOptions & o, const std::string & stage, double f)
{
  if (o.Progress)
  {
    o.Progress(stage, f);
  }
}
} // namespace

std::vector<RigidTransformType::Pointer>
MakeCurvatureChange(const std::vector<RigidTransformType::InputPointType> & centres,
                    double                                                  totalDegrees,
                    double                                                  jitterDegrees,
                    std::mt19937 &                                          rng,
                    std::vector<std::array<double, 3>> *                    jointAngles)
{
  if (!std::isfinite(totalDegrees) || !std::isfinite(jitterDegrees) || jitterDegrees < 0.0)
  {
    itkGenericExceptionMacro(<< "curvature change: the angles must be finite (and the jitter >= 0)");
  }
  std::vector<RigidTransformType::Pointer> motion;
  if (jointAngles)
  {
    jointAngles->clear();
  }
  if (centres.empty())
  {
    return motion;
  }
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  const double perJoint = centres.size() > 1 ? totalDegrees * kDeg / (centres.size() - 1) : 0.0;
  motion.push_back(RigidTransformType::New());
  for (size_t k = 1; k < centres.size(); ++k)
  {
    RigidTransformType::InputPointType pivot;
    for (unsigned d = 0; d < 3; ++d)
    {
      pivot[d] = 0.5 * (centres[k - 1][d] + centres[k][d]);
    }
    const double flex = perJoint * (1.0 + 0.25 * uni(rng));
    const double bend = jitterDegrees * kDeg * uni(rng);
    const double twist = jitterDegrees * kDeg * uni(rng);
    // The joint turns, then the vertebra moves with the one above it.
    motion.push_back(ComposeRigid(motion[k - 1], MakeRigidTransform(pivot, flex, bend, twist, 0, 0, 0)));
    if (jointAngles)
    {
      jointAngles->push_back({ flex, bend, twist });
    }
  }
  // The middle vertebra stays.
  const auto middle = InvertRigid(motion[centres.size() / 2]);
  for (auto & m : motion)
  {
    m = ComposeRigid(middle, m);
  }
  return motion;
}

namespace
{
// Every option both case writers share, checked before anything is built.
void
CheckCaseOptions(const std::string & dir, const PhantomCaseOptions & o)
{
  CheckOption(!dir.empty(), "no output directory given");
  CheckOption(o.Preset == "full" || o.Preset == "small",
              "preset must be \"full\" or \"small\", got \"" + o.Preset + "\"");
  CheckOption(std::isfinite(o.PerturbMM) && o.PerturbMM >= 0.0 && o.PerturbMM <= 50.0,
              "--perturb-mm must be within 0..50");
  CheckOption(std::isfinite(o.CurveChangeDegrees) && std::abs(o.CurveChangeDegrees) <= 60.0,
              "the curvature change must be in [-60, 60] degrees");
  CheckOption(std::isfinite(o.CurveChangeJitterDegrees) && o.CurveChangeJitterDegrees >= 0.0 &&
                o.CurveChangeJitterDegrees <= 10.0,
              "the curvature change's bending and twist bound must be in [0, 10] degrees");
  CheckOption(std::isfinite(o.PerturbDegrees) && o.PerturbDegrees >= 0.0 && o.PerturbDegrees <= 45.0,
              "--perturb-deg must be within 0..45");
  CheckOption(std::isfinite(o.GlobalMM) && o.GlobalMM >= 0.0 && o.GlobalMM <= 50.0,
              "global pose range must be within 0..50 mm");
  CheckOption(std::isfinite(o.GlobalDegrees) && o.GlobalDegrees >= 0.0 && o.GlobalDegrees <= 45.0,
              "global pose range must be within 0..45 degrees");
  CheckOption(std::isfinite(o.DetectorSpacingMM) && o.DetectorSpacingMM >= 0.0, "detector spacing must be >= 0");
  CheckOption(o.DetectorSize <= 4096, "detector size must be <= 4096");
  // The acquisition settings the simulators would refuse only after the CT is
  // built: checked here, before anything is written.
  CheckOption(std::isfinite(o.TubeVoltageKVp) && o.TubeVoltageKVp >= 40.0 && o.TubeVoltageKVp <= 150.0,
              "the tube voltage must be in [40, 150] kVp");
  CheckOption(std::isfinite(o.PhotonsPerPixel) && o.PhotonsPerPixel >= 0.0,
              "the photons per pixel must be finite and >= 0 (0: noiseless)");
  CheckOption(std::isfinite(o.ScatterToPrimaryRatio) && o.ScatterToPrimaryRatio >= 0.0,
              "the scatter-to-primary ratio must be finite and >= 0");
  CheckOption(std::isfinite(o.DetectorBlurSigmaMM) && o.DetectorBlurSigmaMM >= 0.0,
              "the detector blur must be finite and >= 0 mm");
  CheckOption(std::isfinite(o.NoiseSigmaHU) && o.NoiseSigmaHU >= 0.0, "the CT noise must be finite and >= 0 HU");
  CheckOption(std::isfinite(o.CTCropMarginMM) && o.CTCropMarginMM >= 0.0 && o.CTCropMarginMM <= 500.0,
              "the CT crop margin must be in [0, 500] mm");
  CheckOption(std::isfinite(o.MaterialSpacingMM) && o.MaterialSpacingMM >= 0.0 && o.MaterialSpacingMM <= 10.0,
              "material grid spacing must be within 0..10 mm");
  CheckOption(std::isfinite(o.SourceToIsocenterDistance) && std::isfinite(o.SourceToDetectorDistance) &&
                o.SourceToIsocenterDistance > 200.0 && o.SourceToDetectorDistance > o.SourceToIsocenterDistance,
              "C-arm distances must satisfy 200 < SAD < SID");
}

// The preset's detector and material grid, where the options leave them 0.
struct CaseGeometry
{
  unsigned DetectorSize;
  double   DetectorSpacing;
  double   MaterialSpacing;
};

CaseGeometry
GetCaseGeometry(const PhantomCaseOptions & o)
{
  const bool small = o.Preset == "small";
  return { o.DetectorSize > 0 ? o.DetectorSize : (small ? 96u : 512u),
           o.DetectorSpacingMM > 0.0 ? o.DetectorSpacingMM : (small ? 3.2 : 0.6),
           o.MaterialSpacingMM > 0.0 ? o.MaterialSpacingMM : (small ? 2.5 : 1.2) };
}

// The truth of a case from the vertebral centres (CT space, by label,
// superior first): a random global pose about the spine's centre, the
// per-vertebra perturbations on top, then the change of curvature (its own
// random stream, so cases without it keep their poses). `info` receives
// "perturbations" and, with a curve change, its joints.
CaseTruth
MakeTruth(const std::map<int, RigidTransformType::InputPointType> & centers,
          const PhantomCaseOptions &                                o,
          RigidTransformType::InputPointType &                      spineCentre,
          nlohmann::json &                                          info)
{
  std::seed_seq                          seq{ o.Seed, 0xCA5Eu };
  std::mt19937                           rng(seq);
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  spineCentre.Fill(0.0);
  for (const auto & kv : centers)
  {
    for (unsigned d = 0; d < 3; ++d)
    {
      spineCentre[d] += kv.second[d] / centers.size();
    }
  }
  CaseTruth    truth;
  const double ga = o.GlobalDegrees * kDeg;
  {
    const double ax = ga * uni(rng), ay = ga * uni(rng), az = ga * uni(rng);
    const double tx = o.GlobalMM * uni(rng), ty = o.GlobalMM * uni(rng), tz = o.GlobalMM * uni(rng);
    truth.Global = MakeRigidTransform(spineCentre, ax, ay, az, tx, ty, tz);
  }
  nlohmann::json perturbations = nlohmann::json::object();
  for (const auto & kv : centers)
  {
    if (o.PerturbMM > 0.0 || o.PerturbDegrees > 0.0)
    {
      const double pa = o.PerturbDegrees * kDeg;
      const double ax = pa * uni(rng), ay = pa * uni(rng), az = pa * uni(rng);
      const double tx = o.PerturbMM * uni(rng), ty = o.PerturbMM * uni(rng), tz = o.PerturbMM * uni(rng);
      auto         p = MakeRigidTransform(kv.second, ax, ay, az, tx, ty, tz);
      truth.Vertebrae[kv.first] = ComposeRigid(p, truth.Global);
      perturbations[std::to_string(kv.first)] = { { "angles_rad", { ax, ay, az } }, { "translation", { tx, ty, tz } } };
    }
    else
    {
      truth.Vertebrae[kv.first] = ComposeRigid(MakeRigidTransform(kv.second, 0, 0, 0, 0, 0, 0), truth.Global);
    }
  }
  info["perturbations"] = perturbations;

  nlohmann::json curve = nlohmann::json::array();
  if (o.CurveChangeDegrees != 0.0 && centers.size() > 1)
  {
    std::seed_seq                                   curveSeq{ o.Seed, 0xC0BEu };
    std::mt19937                                    curveRng(curveSeq);
    std::vector<int>                                labels;
    std::vector<RigidTransformType::InputPointType> c;
    for (const auto & kv : centers)
    {
      labels.push_back(kv.first);
      c.push_back(kv.second);
    }
    std::vector<std::array<double, 3>> angles;
    const auto motion = MakeCurvatureChange(c, o.CurveChangeDegrees, o.CurveChangeJitterDegrees, curveRng, &angles);
    for (size_t k = 0; k < labels.size(); ++k)
    {
      // The bone at world p is the CT's at truth(p): the bend undone.
      truth.Vertebrae[labels[k]] = ComposeRigid(InvertRigid(motion[k]), truth.Vertebrae.at(labels[k]));
      if (k > 0)
      {
        curve.push_back({ { "joint", std::to_string(labels[k - 1]) + "-" + std::to_string(labels[k]) },
                          { "angles_rad", { angles[k - 1][0], angles[k - 1][1], angles[k - 1][2] } } });
      }
    }
  }
  if (!curve.empty())
  {
    info["curvature_change_deg"] = o.CurveChangeDegrees;
    info["curvature_change_jitter_deg"] = o.CurveChangeJitterDegrees;
    info["curvature_change_joints"] = curve;
  }
  nlohmann::json c = nlohmann::json::object();
  for (const auto & kv : centers)
  {
    c[std::to_string(kv.first)] = { kv.second[0], kv.second[1], kv.second[2] };
  }
  info["vertebra_centers_ct"] = c;
  return truth;
}

using MaterialImageType = XRayAcquisitionSimulator::MaterialImageType;
using XRayImageType = XRayAcquisitionSimulator::OutputImageType;

// The AP and lateral views, centred on the spine in the world, and their
// simulated X-rays of the material volumes.
void
SimulateViews(const MaterialImageType *                  softTissue,
              const MaterialImageType *                  bone,
              const CaseTruth &                          truth,
              const RigidTransformType::InputPointType & spineCentre,
              const PhantomCaseOptions &                 o,
              XRayViewGeometry                           views[2],
              XRayImageType::Pointer                     images[2])
{
  const CaseGeometry               g = GetCaseGeometry(o);
  const auto                       iso = InvertRigid(truth.Global)->TransformPoint(spineCentre);
  XRayViewGeometry::CArmParameters carm;
  carm.SourceToIsocenterDistance = o.SourceToIsocenterDistance;
  carm.SourceToDetectorDistance = o.SourceToDetectorDistance;
  carm.DetectorSize[0] = g.DetectorSize;
  carm.DetectorSize[1] = g.DetectorSize;
  carm.DetectorSpacing.Fill(g.DetectorSpacing);
  for (unsigned d = 0; d < 3; ++d)
  {
    carm.Isocenter[d] = iso[d];
  }
  const double       pixelAtIso = g.DetectorSpacing * o.SourceToIsocenterDistance / o.SourceToDetectorDistance;
  const char * const names[2] = { "ap", "lat" };
  for (unsigned v = 0; v < 2; ++v)
  {
    carm.GantryAngleDegrees = v == 0 ? 0.0 : 90.0;
    views[v] = XRayViewGeometry::FromCArm(carm);
    auto sim = XRayAcquisitionSimulator::New();
    sim->SetSoftTissueDensity(softTissue);
    sim->SetBoneDensity(bone);
    sim->SetGeometry(views[v]);
    sim->SetTubeVoltageKVp(o.TubeVoltageKVp);
    sim->SetPhotonsPerPixel(o.PhotonsPerPixel);
    sim->SetScatterToPrimaryRatio(o.ScatterToPrimaryRatio);
    sim->SetDetectorBlurSigmaMM(o.DetectorBlurSigmaMM);
    // Sub-rays average the pixel's area; they matter where a pixel's footprint
    // at the isocentre is not much smaller than a material voxel.
    sim->SetSupersampling(pixelAtIso * 2.0 >= g.MaterialSpacing ? 2u : 1u);
    sim->SetSeed(o.Seed * 2u + v + 1u);
    sim->SetNumberOfWorkUnits(o.NumberOfWorkUnits);
    sim->Update();
    images[v] = sim->GetOutput();
    Report(o, std::string("xray_") + names[v], 0.55 + 0.13 * (v + 1));
  }
}

// What every case's truth.json says of its acquisition.
void
AddAcquisitionInfo(const PhantomCaseOptions & o, nlohmann::json & info)
{
  info["seed"] = o.Seed;
  info["levels"] = o.Levels;
  info["perturb_mm"] = o.PerturbMM;
  info["perturb_deg"] = o.PerturbDegrees;
  info["global_range_mm"] = o.GlobalMM;
  info["global_range_deg"] = o.GlobalDegrees;
  info["preset"] = o.Preset;
  info["ct_noise_sigma_hu"] = o.NoiseSigmaHU;
  info["ct_crop_margin_mm"] = o.CTCropMarginMM;
  info["xray"] = { { "kvp", o.TubeVoltageKVp },
                   { "photons_per_pixel", o.PhotonsPerPixel },
                   { "scatter_to_primary", o.ScatterToPrimaryRatio },
                   { "detector_blur_sigma_mm", o.DetectorBlurSigmaMM },
                   { "material_spacing_mm", GetCaseGeometry(o).MaterialSpacing },
                   { "sad_mm", o.SourceToIsocenterDistance },
                   { "sid_mm", o.SourceToDetectorDistance } };
}

// Writes the case's files, all or nothing: the CT and labels (cropped across
// the spine when asked), the X-rays, the views and the truth.
void
WriteCaseFiles(const std::string &          dir,
               CTImageType::ConstPointer    ct,
               LabelImageType::ConstPointer labels,
               const XRayImageType::Pointer images[2],
               const XRayViewGeometry       views[2],
               const CaseTruth &            truth,
               const PhantomCaseOptions &   o)
{
  Report(o, "write", 0.85);
  const std::filesystem::path d(dir);
  std::vector<std::string>    written;
  try
  {
    auto add = [&](const std::string & name) {
      written.push_back((d / name).string());
      return written.back();
    };
    if (o.CTCropMarginMM > 0.0)
    {
      CropToSpine(ct, labels, o.CTCropMarginMM);
    }
    WriteImageAtomic(ct.GetPointer(), add("ct.nii.gz"));
    WriteImageAtomic(labels.GetPointer(), add("labels.nii.gz"));
    WriteImageAtomic(images[0].GetPointer(), add("xray_ap.mha"));
    WriteImageAtomic(images[1].GetPointer(), add("xray_lat.mha"));
    views[0].WriteJSON(add("view_ap.json"));
    views[1].WriteJSON(add("view_lat.json"));
    WriteCaseTruth(add("truth.json"), truth);
  }
  catch (...)
  {
    for (const auto & f : written)
    {
      std::error_code ec;
      std::filesystem::remove(f, ec);
    }
    throw;
  }
  Report(o, "done", 1.0);
}
} // namespace

void
WritePhantomCase(const std::string & dir, const PhantomCaseOptions & o)
{
  CheckCaseOptions(dir, o);
  const bool         small = o.Preset == "small";
  const CaseGeometry geometry = GetCaseGeometry(o);

  auto gen = SpinePhantomGenerator::New();
  gen->SetPreset(small ? SpinePhantomGenerator::SizePreset::Small : SpinePhantomGenerator::SizePreset::Full);
  gen->SetLevels(o.Levels);
  gen->SetCurvatureDegrees(o.CurvatureDegrees);
  gen->SetNoiseSigmaHU(o.NoiseSigmaHU);
  gen->SetSeed(o.Seed);
  gen->SetNumberOfWorkUnits(o.NumberOfWorkUnits);

  // Fail early if the folder cannot be made.
  MakeDirectories(dir);

  // ---- CT and labels.
  Report(o, "ct", 0.0);
  gen->Update();
  Report(o, "ct", 0.3);

  // ---- Truth: a random global pose, per-vertebra perturbations, the curve change.
  nlohmann::json                     info;
  RigidTransformType::InputPointType spineCentre;
  info["generator"] = "SpineReg SpinePhantomGenerator + XRayAcquisitionSimulator";
  const CaseTruth truth = MakeTruth(gen->GetVertebraCenters(), o, spineCentre, info);

  // ---- Material volumes of the intraoperative anatomy on a world grid that
  // holds the body outline and the views' cone over the detector height.
  Report(o, "materials", 0.3);
  const double coneHalf = 0.5 * geometry.DetectorSize * geometry.DetectorSpacing *
                          (o.SourceToIsocenterDistance + 180.0) / o.SourceToDetectorDistance;
  SpinePhantomGenerator::PointType lower, upper;
  gen->GetBodyBoundingBox(0.0, lower, upper);
  const double margin = o.GlobalMM + 5.0;
  const double zc = 0.5 * (lower[2] + upper[2]);
  const double zHalf = std::max(0.5 * (upper[2] - lower[2]) + 20.0, coneHalf + 10.0) + margin;
  auto         grid = MaterialImageType::New();
  {
    MaterialImageType::SizeType  size;
    MaterialImageType::PointType origin;
    const double                 lo[3] = { lower[0] - margin, lower[1] - margin, zc - zHalf };
    const double                 hi[3] = { upper[0] + margin, upper[1] + margin, zc + zHalf };
    for (unsigned d = 0; d < 3; ++d)
    {
      size[d] = static_cast<SizeValueType>(std::ceil((hi[d] - lo[d]) / geometry.MaterialSpacing));
      origin[d] = 0.5 * (lo[d] + hi[d]) - 0.5 * (size[d] - 1.0) * geometry.MaterialSpacing;
    }
    grid->SetRegions(MaterialImageType::RegionType(size));
    grid->SetOrigin(origin);
    MaterialImageType::SpacingType sp;
    sp.Fill(geometry.MaterialSpacing);
    grid->SetSpacing(sp);
  }
  const auto materials = gen->GenerateMaterialVolumes(grid, truth, 1u);
  Report(o, "materials", 0.55);

  // ---- X-ray views (AP and lateral, centred on the spine in the world).
  XRayViewGeometry       views[2];
  XRayImageType::Pointer images[2];
  SimulateViews(materials.SoftTissue, materials.Bone, truth, spineCentre, o, views, images);

  // ---- Description of how the case was made.
  AddAcquisitionInfo(o, info);
  info["curvature_deg"] = o.CurvatureDegrees;
  CaseTruth written = truth;
  written.InfoJSON = info.dump();
  WriteCaseFiles(dir, gen->GetCT(), gen->GetLabels(), images, views, written, o);
}

namespace
{
// The given CT's HU as the two materials of XRayAcquisitionSimulator, with the
// calibration of SpineReg's phantom (cortical bone 1250 HU is 1.85 g/cm^3 of
// ICRU-44 bone): below 0 HU water of density 1 + HU / 1000 (air to water),
// above it a mixture of water and cortical bone by volume, HU / 1250 of bone.
constexpr double kCorticalBoneHU = 1250.0;
constexpr double kCorticalBoneDensity = 1.85;
// What fills the place a moved vertebra left in the CT (soft tissue).
constexpr double kVacatedHU = 40.0;

inline void
MaterialsOfHU(double hu, float & soft, float & bone)
{
  if (hu < 0.0)
  {
    soft = static_cast<float>(std::max(0.0, 1.0 + hu / 1000.0));
    bone = 0.0f;
    return;
  }
  const double f = hu / kCorticalBoneHU;
  soft = static_cast<float>(std::max(0.0, 1.0 - f));
  bone = static_cast<float>(kCorticalBoneDensity * f);
}

// A world-grid index -> CT continuous index map, x -> A x + b, for one pose
// (world -> CT) and the label it moves (0: the global pose).
struct IndexMap
{
  double A[3][3];
  double b[3];
  int    Label;
};

IndexMap
MakeIndexMap(const MaterialImageType * grid, const CTImageType * ct, const RigidTransformType * pose, int label)
{
  // CT index = P (R (o + S x) + t - o_ct), P = the CT's physical-to-index matrix.
  const auto & m = pose->GetMatrix();
  const auto   t = pose->GetOffset();
  // The CT's physical-to-index matrix: inverse direction over spacing.
  const auto & invDir = ct->GetInverseDirection();
  double       P[3][3];
  for (unsigned r = 0; r < 3; ++r)
  {
    for (unsigned c = 0; c < 3; ++c)
    {
      P[r][c] = invDir(r, c) / ct->GetSpacing()[r];
    }
  }
  const auto & go = grid->GetOrigin();
  const auto & gs = grid->GetSpacing();
  const auto & co = ct->GetOrigin();
  IndexMap     map;
  map.Label = label;
  double q[3];
  for (unsigned r = 0; r < 3; ++r)
  {
    q[r] = t[r] - co[r];
    for (unsigned c = 0; c < 3; ++c)
    {
      q[r] += m(r, c) * go[c];
    }
  }
  for (unsigned r = 0; r < 3; ++r)
  {
    map.b[r] = 0.0;
    for (unsigned c = 0; c < 3; ++c)
    {
      map.b[r] += P[r][c] * q[c];
      double a = 0.0;
      for (unsigned k = 0; k < 3; ++k)
      {
        a += P[r][k] * m(k, c);
      }
      map.A[r][c] = a * gs[c];
    }
  }
  return map;
}

bool
SamePose(const RigidTransformType * a, const RigidTransformType * b)
{
  for (unsigned r = 0; r < 3; ++r)
  {
    if (std::abs(a->GetOffset()[r] - b->GetOffset()[r]) > 1e-9)
    {
      return false;
    }
    for (unsigned c = 0; c < 3; ++c)
    {
      if (std::abs(a->GetMatrix()(r, c) - b->GetMatrix()(r, c)) > 1e-12)
      {
        return false;
      }
    }
  }
  return true;
}

// The material volumes of the intraoperative anatomy made from a CT: at world
// point p the bone of moved vertebra v is the CT's at truth.Vertebrae[v](p)
// where the label map there says v; elsewhere the CT at truth.Global(p), the
// places the moved vertebrae left filled with soft tissue; air outside the CT.
// The grid covers the CT's box in the world, grown by `marginMM`.
void
MaterialsFromCT(const CTImageType *          ct,
                const LabelImageType *       labels,
                const CaseTruth &            truth,
                double                       spacingMM,
                double                       marginMM,
                unsigned                     workUnits,
                MaterialImageType::Pointer & soft,
                MaterialImageType::Pointer & bone)
{
  // The CT's box (voxel edges) in the world.
  const auto size = ct->GetBufferedRegion().GetSize();
  const auto toWorld = InvertRigid(truth.Global);
  double     lo[3], hi[3];
  for (unsigned d = 0; d < 3; ++d)
  {
    lo[d] = std::numeric_limits<double>::max();
    hi[d] = std::numeric_limits<double>::lowest();
  }
  for (unsigned corner = 0; corner < 8; ++corner)
  {
    ContinuousIndex<double, 3> ci;
    for (unsigned d = 0; d < 3; ++d)
    {
      ci[d] = (corner >> d & 1u) ? size[d] - 0.5 : -0.5;
    }
    Point<double, 3> p;
    ct->TransformContinuousIndexToPhysicalPoint(ci, p);
    const auto w = toWorld->TransformPoint(p);
    for (unsigned d = 0; d < 3; ++d)
    {
      lo[d] = std::min(lo[d], w[d] - marginMM);
      hi[d] = std::max(hi[d], w[d] + marginMM);
    }
  }
  MaterialImageType::SizeType    gsize;
  MaterialImageType::PointType   origin;
  MaterialImageType::SpacingType sp;
  sp.Fill(spacingMM);
  for (unsigned d = 0; d < 3; ++d)
  {
    gsize[d] = static_cast<SizeValueType>(std::ceil((hi[d] - lo[d]) / spacingMM));
    origin[d] = 0.5 * (lo[d] + hi[d]) - 0.5 * (gsize[d] - 1.0) * spacingMM;
  }
  auto make = [&]() {
    auto image = MaterialImageType::New();
    image->SetRegions(MaterialImageType::RegionType(gsize));
    image->SetOrigin(origin);
    image->SetSpacing(sp);
    image->Allocate();
    return image;
  };
  soft = make();
  bone = make();

  // The moved vertebrae first (label order), then the global pose.
  std::vector<IndexMap> moved;
  for (const auto & kv : truth.Vertebrae)
  {
    if (!SamePose(kv.second, truth.Global))
    {
      moved.push_back(MakeIndexMap(soft, ct, kv.second, kv.first));
    }
  }
  const IndexMap global = MakeIndexMap(soft, ct, truth.Global, 0);

  const float *          hu = ct->GetBufferPointer();
  const LabelPixelType * lab = labels->GetBufferPointer();
  const long             n[3] = { static_cast<long>(size[0]), static_cast<long>(size[1]), static_cast<long>(size[2]) };
  const long             sy = n[0], sz = n[0] * n[1];
  auto                   labelAt = [&](const double c[3]) -> int {
    long i[3];
    for (unsigned d = 0; d < 3; ++d)
    {
      i[d] = std::lround(c[d]);
      if (i[d] < 0 || i[d] >= n[d])
      {
        return -1;
      }
    }
    return lab[i[0] + i[1] * sy + i[2] * sz];
  };
  // Trilinear HU; air outside the CT.
  auto huAt = [&](const double c[3]) -> double {
    long   i0[3];
    double f[3];
    for (unsigned d = 0; d < 3; ++d)
    {
      const double fl = std::floor(c[d]);
      i0[d] = static_cast<long>(fl);
      f[d] = c[d] - fl;
    }
    double v = 0.0;
    for (unsigned corner = 0; corner < 8; ++corner)
    {
      double w = 1.0;
      long   off = 0;
      bool   inside = true;
      for (unsigned d = 0; d < 3; ++d)
      {
        const long k = i0[d] + (corner >> d & 1u);
        w *= (corner >> d & 1u) ? f[d] : 1.0 - f[d];
        inside = inside && k >= 0 && k < n[d];
        off += k * (d == 0 ? 1 : d == 1 ? sy : sz);
      }
      v += w * (inside ? static_cast<double>(hu[off]) : -1000.0);
    }
    return v;
  };
  float *    softOut = soft->GetBufferPointer();
  float *    boneOut = bone->GetBufferPointer();
  const long gx = static_cast<long>(gsize[0]), gy = static_cast<long>(gsize[1]);
  auto       threader = MultiThreaderBase::New();
  if (workUnits > 0)
  {
    threader->SetNumberOfWorkUnits(workUnits);
  }
  threader->ParallelizeArray(
    0,
    static_cast<SizeValueType>(gsize[2]),
    [&](SizeValueType k) {
      for (long j = 0; j < gy; ++j)
      {
        for (long i = 0; i < gx; ++i)
        {
          const double x[3] = { static_cast<double>(i), static_cast<double>(j), static_cast<double>(k) };
          auto         apply = [&](const IndexMap & m, double c[3]) {
            for (unsigned r = 0; r < 3; ++r)
            {
              c[r] = m.A[r][0] * x[0] + m.A[r][1] * x[1] + m.A[r][2] * x[2] + m.b[r];
            }
          };
          double c[3];
          double value = 0.0;
          bool   found = false;
          for (const auto & m : moved)
          {
            apply(m, c);
            if (labelAt(c) == m.Label)
            {
              value = huAt(c);
              found = true;
              break;
            }
          }
          if (!found)
          {
            apply(global, c);
            const int  l = labelAt(c);
            const bool vacated =
              l > 0 && std::any_of(moved.begin(), moved.end(), [l](const IndexMap & m) { return m.Label == l; });
            value = vacated ? kVacatedHU : huAt(c);
          }
          const size_t o = static_cast<size_t>(i + gx * (j + gy * static_cast<long>(k)));
          MaterialsOfHU(value, softOut[o], boneOut[o]);
        }
      }
    },
    nullptr);
}
} // namespace

void
WriteCTCase(const std::string &        dir,
            const CTImageType *        ct,
            const LabelImageType *     labels,
            const PhantomCaseOptions & o)
{
  CheckCaseOptions(dir, o);
  CheckOption(ct != nullptr && labels != nullptr, "no CT or no label map given");
  const auto size = ct->GetBufferedRegion().GetSize();
  CheckOption(size[0] > 1 && size[1] > 1 && size[2] > 1, "the CT is empty (or one voxel thick)");
  CheckImageIsUsable(ct, "CT");
  CheckLabelMapMatches(ct, labels);
  const auto present = ComputeLabelInfo(labels);
  // The levels as label values, each in the label map.
  const auto dash = o.Levels.find('-');
  const auto firstName = o.Levels.substr(0, dash);
  const auto lastName = dash == std::string::npos ? firstName : o.Levels.substr(dash + 1);
  const int  first = VertebraLabelFromName(firstName, present);
  const int  last = VertebraLabelFromName(lastName, present);
  CheckOption(first > 0 && last >= first,
              "levels \"" + o.Levels + "\" are not a range of vertebrae (e.g. \"L1-L5\", \"T12-L3\", \"L3\")");
  std::map<int, RigidTransformType::InputPointType> centers;
  for (int l = first; l <= last; ++l)
  {
    const auto it = std::find_if(present.begin(), present.end(), [l](const LabelInfo & i) { return i.Label == l; });
    CheckOption(it != present.end(),
                VertebraName(l, present) + " (label " + std::to_string(l) + ") of levels \"" + o.Levels +
                  "\" is not in the label map");
    centers[l] = it->Centroid;
  }
  MakeDirectories(dir);

  Report(o, "ct", 0.0);
  nlohmann::json                     info;
  RigidTransformType::InputPointType spineCentre;
  info["generator"] = "SpineReg XRayAcquisitionSimulator on a given CT";
  info["hu_cortical_bone"] = kCorticalBoneHU;
  const CaseTruth truth = MakeTruth(centers, o, spineCentre, info);

  Report(o, "materials", 0.3);
  MaterialImageType::Pointer soft, bone;
  MaterialsFromCT(
    ct, labels, truth, GetCaseGeometry(o).MaterialSpacing, o.PerturbMM + 20.0, o.NumberOfWorkUnits, soft, bone);
  Report(o, "materials", 0.55);

  XRayViewGeometry       views[2];
  XRayImageType::Pointer images[2];
  SimulateViews(soft, bone, truth, spineCentre, o, views, images);
  soft = nullptr;
  bone = nullptr;

  // The CT handed to the registration: the given one with noise of its own
  // (the X-rays saw the CT without it), the labels as given.
  auto noisy = CTImageType::New();
  noisy->CopyInformation(ct);
  noisy->SetRegions(ct->GetBufferedRegion());
  noisy->Allocate();
  {
    std::seed_seq                    seq{ o.Seed, 0xC7u };
    std::mt19937                     rng(seq);
    std::normal_distribution<double> normal(0.0, 1.0);
    const float *                    in = ct->GetBufferPointer();
    float *                          out = noisy->GetBufferPointer();
    const size_t                     count = ct->GetBufferedRegion().GetNumberOfPixels();
    for (size_t i = 0; i < count; ++i)
    {
      out[i] = static_cast<float>(in[i] + (o.NoiseSigmaHU > 0.0 ? o.NoiseSigmaHU * normal(rng) : 0.0));
    }
  }

  AddAcquisitionInfo(o, info);
  CaseTruth written = truth;
  written.InfoJSON = info.dump();
  WriteCaseFiles(dir, noisy.GetPointer(), labels, images, views, written, o);
}

} // namespace spinereg
} // namespace itk
