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

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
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
CropToSpine(CTImageType::Pointer & ct, LabelImageType::Pointer & labels, double marginMM)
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

void
WritePhantomCase(const std::string & dir, const PhantomCaseOptions & o)
{
  // ---- Options.
  CheckOption(!dir.empty(), "no output directory given");
  CheckOption(o.Preset == "full" || o.Preset == "small",
              "preset must be \"full\" or \"small\", got \"" + o.Preset + "\"");
  const bool small = o.Preset == "small";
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
  const unsigned detSize = o.DetectorSize > 0 ? o.DetectorSize : (small ? 96u : 512u);
  const double   detSpacing = o.DetectorSpacingMM > 0.0 ? o.DetectorSpacingMM : (small ? 3.2 : 0.6);
  const double   matSpacing = o.MaterialSpacingMM > 0.0 ? o.MaterialSpacingMM : (small ? 2.5 : 1.2);

  const double sad = o.SourceToIsocenterDistance;
  const double sid = o.SourceToDetectorDistance;
  CheckOption(std::isfinite(sad) && std::isfinite(sid) && sad > 200.0 && sid > sad,
              "C-arm distances must satisfy 200 < SAD < SID");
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

  // ---- Truth: a random global pose, and per-vertebra perturbations on top.
  std::seed_seq                          seq{ o.Seed, 0xCA5Eu };
  std::mt19937                           rng(seq);
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  const auto                             centers = gen->GetVertebraCenters();
  RigidTransformType::InputPointType     spineCentre;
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

  // ---- Curvature change: rotations about the joints, the middle vertebra fixed
  // (its own random stream, so cases without it keep their poses).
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

  // ---- Material volumes of the intraoperative anatomy on a world grid that
  // holds the body outline and the views' cone over the detector height.
  Report(o, "materials", 0.3);
  const double                     coneHalf = 0.5 * detSize * detSpacing * (sad + 180.0) / sid;
  SpinePhantomGenerator::PointType lower, upper;
  gen->GetBodyBoundingBox(0.0, lower, upper);
  const double margin = o.GlobalMM + 5.0;
  const double zc = 0.5 * (lower[2] + upper[2]);
  const double zHalf = std::max(0.5 * (upper[2] - lower[2]) + 20.0, coneHalf + 10.0) + margin;
  auto         grid = SpinePhantomGenerator::MaterialImageType::New();
  {
    SpinePhantomGenerator::MaterialImageType::SizeType  size;
    SpinePhantomGenerator::MaterialImageType::PointType origin;
    const double                                        lo[3] = { lower[0] - margin, lower[1] - margin, zc - zHalf };
    const double                                        hi[3] = { upper[0] + margin, upper[1] + margin, zc + zHalf };
    for (unsigned d = 0; d < 3; ++d)
    {
      size[d] = static_cast<SizeValueType>(std::ceil((hi[d] - lo[d]) / matSpacing));
      origin[d] = 0.5 * (lo[d] + hi[d]) - 0.5 * (size[d] - 1.0) * matSpacing;
    }
    grid->SetRegions(SpinePhantomGenerator::MaterialImageType::RegionType(size));
    grid->SetOrigin(origin);
    SpinePhantomGenerator::MaterialImageType::SpacingType sp;
    sp.Fill(matSpacing);
    grid->SetSpacing(sp);
  }
  const auto materials = gen->GenerateMaterialVolumes(grid, truth, 1u);
  Report(o, "materials", 0.55);

  // ---- X-ray views (AP and lateral, centred on the spine in the world).
  auto                             inverse = InvertRigid(truth.Global);
  const auto                       iso = inverse->TransformPoint(spineCentre);
  XRayViewGeometry::CArmParameters carm;
  carm.SourceToIsocenterDistance = sad;
  carm.SourceToDetectorDistance = sid;
  carm.DetectorSize[0] = detSize;
  carm.DetectorSize[1] = detSize;
  carm.DetectorSpacing.Fill(detSpacing);
  for (unsigned d = 0; d < 3; ++d)
  {
    carm.Isocenter[d] = iso[d];
  }
  const double                                       pixelAtIso = detSpacing * sad / sid;
  XRayViewGeometry                                   views[2];
  XRayAcquisitionSimulator::OutputImageType::Pointer images[2];
  const char * const                                 names[2] = { "ap", "lat" };
  for (unsigned v = 0; v < 2; ++v)
  {
    carm.GantryAngleDegrees = v == 0 ? 0.0 : 90.0;
    views[v] = XRayViewGeometry::FromCArm(carm);
    auto sim = XRayAcquisitionSimulator::New();
    sim->SetSoftTissueDensity(materials.SoftTissue);
    sim->SetBoneDensity(materials.Bone);
    sim->SetGeometry(views[v]);
    sim->SetTubeVoltageKVp(o.TubeVoltageKVp);
    sim->SetPhotonsPerPixel(o.PhotonsPerPixel);
    sim->SetScatterToPrimaryRatio(o.ScatterToPrimaryRatio);
    sim->SetDetectorBlurSigmaMM(o.DetectorBlurSigmaMM);
    // Sub-rays average the pixel's area; they matter where a pixel's footprint
    // at the isocentre is not much smaller than a material voxel.
    sim->SetSupersampling(pixelAtIso * 2.0 >= matSpacing ? 2u : 1u);
    sim->SetSeed(o.Seed * 2u + v + 1u);
    sim->SetNumberOfWorkUnits(o.NumberOfWorkUnits);
    sim->Update();
    images[v] = sim->GetOutput();
    Report(o, std::string("xray_") + names[v], 0.55 + 0.13 * (v + 1));
  }

  // ---- Description of how the case was made.
  nlohmann::json info;
  info["generator"] = "SpineReg SpinePhantomGenerator + XRayAcquisitionSimulator";
  info["seed"] = o.Seed;
  info["levels"] = o.Levels;
  info["curvature_deg"] = o.CurvatureDegrees;
  info["perturb_mm"] = o.PerturbMM;
  info["perturb_deg"] = o.PerturbDegrees;
  info["global_range_mm"] = o.GlobalMM;
  info["global_range_deg"] = o.GlobalDegrees;
  info["preset"] = o.Preset;
  info["ct_noise_sigma_hu"] = o.NoiseSigmaHU;
  info["ct_crop_margin_mm"] = o.CTCropMarginMM;
  info["perturbations"] = perturbations;
  if (!curve.empty())
  {
    info["curvature_change_deg"] = o.CurveChangeDegrees;
    info["curvature_change_jitter_deg"] = o.CurveChangeJitterDegrees;
    info["curvature_change_joints"] = curve;
  }
  info["xray"] = { { "kvp", o.TubeVoltageKVp },
                   { "photons_per_pixel", o.PhotonsPerPixel },
                   { "scatter_to_primary", o.ScatterToPrimaryRatio },
                   { "detector_blur_sigma_mm", o.DetectorBlurSigmaMM },
                   { "material_spacing_mm", matSpacing },
                   { "sad_mm", sad },
                   { "sid_mm", sid } };
  nlohmann::json c = nlohmann::json::object();
  for (const auto & kv : centers)
  {
    c[std::to_string(kv.first)] = { kv.second[0], kv.second[1], kv.second[2] };
  }
  info["vertebra_centers_ct"] = c;
  truth.InfoJSON = info.dump();

  // ---- Write, all or nothing.
  Report(o, "write", 0.85);
  const std::filesystem::path d(dir);
  std::vector<std::string>    written;
  try
  {
    auto add = [&](const std::string & name) {
      written.push_back((d / name).string());
      return written.back();
    };
    CTImageType::Pointer    ct = gen->GetCT();
    LabelImageType::Pointer labels = gen->GetLabels();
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

} // namespace spinereg
} // namespace itk
