/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// Groupwise registration on the phantom, starting from the spine's true
// global pose (what an ideal rigid registration gives).
//
// RecoversACurvatureChangeBetterThanRigid (full preset, L2-L4, the
// ultrasound's spine bent by 20 deg about the joints, the springs resting in
// the CT's own shape) asserts that the groupwise step recovers most of the
// bend: the TRE sum below 0.7 of the rigid pose's, every vertebra under 5 mm;
// RecoversAWholeLumbarCurvatureChange the same for L1-L5 (below 0.6).
//
// OptimisesBCLC2OnThePhantom (small preset, the ultrasound's vertebrae
// moved by +-4 mm / +-4 deg, the CT natural, the springs resting in its
// shape) checks that the pipeline runs and raises BCLC2 and LC2 above their
// values at the start.
#include "itkGroupwiseLC2Metric.h"
#include "itkSpineRegGroupwiseRegistration.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegRigidPose.h"
#include "itkSpineRegVertebraPerturbation.h"
#include "spineregGroupwiseCases.h"
#include "itkSpineRegCaseTruth.h"

#include "itkSpineRegEvaluationCase.h"

#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <unistd.h>

namespace
{
struct PhantomCase
{
  itk::spinereg::CTImageType::Pointer         CT;
  itk::spinereg::LabelImageType::Pointer      Labels;
  itk::spinereg::UltrasoundImageType::Pointer US;
  itk::spinereg::CaseTruth                    Truth;
  itk::Vector<double, 3>                      Beam;
  double                                      Seconds{ 0.0 };
};

/** Reads a case written by spineregGroupwiseCases.h. */
PhantomCase
ReadPhantomCase(const std::string & dir)
{
  using namespace itk::spinereg;
  PhantomCase c;
  c.CT = ReadImage<CTImageType>(dir + "/ct.nii.gz", "CT");
  c.Labels = ReadImage<LabelImageType>(dir + "/labels.nii.gz", "labels");
  c.US = ReadImage<UltrasoundImageType>(dir + "/us.nii.gz", "ultrasound");
  c.Truth = ReadCaseTruthDirectory(dir);
  c.Beam = ReadCaseBeamDirection(dir);
  return c;
}

/** Writes and reads an L2-L4 phantom case (Testing/Groupwise cases, seed 4) whose
 * ultrasound vertebrae are perturbed by +-perturb mm / deg. */
PhantomCase
MakeSmallPhantomCase(double perturb)
{
  using namespace itk::spinereg;
  const std::string  dir = std::string(::testing::TempDir()) + "/spinereg_gw_phantom_" + std::to_string(::getpid());
  PhantomCaseOptions o;
  o.Preset = "small";
  o.Levels = "L2-L4";
  o.Seed = 4;
  o.PerturbMM = perturb;
  o.PerturbDegrees = perturb;
  const auto t0 = std::chrono::steady_clock::now();
  spinereg::WriteGroupwisePhantomCase(dir, o);
  PhantomCase c = ReadPhantomCase(dir);
  c.Seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return c;
}

/** A vertebra's CT box corners in the world, through its true pose (world -> CT). */
itk::spinereg::PointListType
CornersInWorld(const itk::spinereg::RigidTransformType * truth, const itk::spinereg::PointListType & corners)
{
  const auto                   inverse = itk::spinereg::InvertRigid(truth);
  itk::spinereg::PointListType world;
  for (const auto & p : corners)
  {
    world.push_back(inverse->TransformPoint(p));
  }
  return world;
}

} // namespace

TEST(GroupwisePhantom, OptimisesBCLC2OnThePhantom)
{
  using namespace itk::spinereg;
  const PhantomCase pc = MakeSmallPhantomCase(4.0);
  const double      caseSeconds = pc.Seconds;
  const auto &      ct = pc.CT;
  const auto &      labels = pc.Labels;
  const auto &      us = pc.US;
  const auto &      truth = pc.Truth;
  const auto &      beam = pc.Beam;
  // LC2 at the true per-vertebra poses and at the rigid pose (diagnostics), on
  // the CT through coupling gel (as the registration sees it).
  const auto gel = ReplaceOutsideAirWithCouplingGel(ct);
  for (unsigned shrink : { 1u, 2u })
  {
    auto infos0 = ComputeLabelInfo(labels);
    auto p = itk::VertebraRigidParameterization::New();
    p->InitializeFromPose(infos0, truth.Global);
    auto mask = UltrasoundMaskImageType::New();
    mask->CopyInformation(us);
    mask->SetRegions(us->GetLargestPossibleRegion());
    mask->Allocate();
    for (size_t v = 0; v < us->GetBufferedRegion().GetNumberOfPixels(); ++v)
    {
      mask->GetBufferPointer()[v] = us->GetBufferPointer()[v] != 0.0f;
    }
    auto m = itk::GroupwiseLC2Metric::New();
    m->SetFixedImage(us);
    m->SetFixedImageMask(mask);
    m->SetMovingImage(gel);
    m->SetBackgroundTransform(truth.Global);
    m->SetLabelImage(labels);
    m->SetParameterization(p);
    m->SetBeamDirection(beam);
    m->SetEvaluationShrinkFactor(shrink);
    m->Initialize();
    const double                             atRigid = -m->GetValue();
    std::vector<int>                         ls;
    std::vector<RigidTransformType::Pointer> ts;
    for (const auto & kv : truth.Vertebrae)
    {
      ls.push_back(kv.first);
      ts.push_back(ToRigidTransform(kv.second, p->GetTransform(p->GetBlockOfLabel(kv.first))->GetCenter()));
    }
    p->SetBlocks(ls, ts);
    std::cout << "shrink " << shrink << ": LC2 at the rigid pose " << atRigid << ", at the true poses "
              << -m->GetValue() << std::endl;
  }
  UltrasoundGroupwiseRegistrationOptions opt;
  opt.RigidInitialization = false;
  opt.Sigma = 1.0;
  opt.Seed = 2;
  const auto r = RegisterUltrasoundGroupwise(ct, us, beam, labels, truth.Global, opt);
  const auto infos = ComputeLabelInfo(labels);
  ASSERT_EQ(infos.size(), 3u);
  for (const auto & info : infos)
  {
    const auto * t = truth.Vertebrae.at(info.Label).GetPointer();
    const auto   world = CornersInWorld(t, info.Corners);
    const double rigid = ComputeTargetRegistrationError(truth.Global, t, world);
    const int    b = r.Vertebrae->GetBlockOfLabel(info.Label);
    const double group = ComputeTargetRegistrationError(r.Vertebrae->GetTransform(b), t, world);
    std::cout << VertebraName(info.Label) << ": rigid TRE " << rigid << " mm, groupwise " << group << " mm"
              << std::endl;
  }
  std::cout << "case written in " << caseSeconds << " s; groupwise " << r.GroupwiseSeconds << " s, " << r.Evaluations
            << " evaluations, LC2 " << r.LC2Initial << " -> " << r.LC2Final << ", E " << r.EnergyInitial << " -> "
            << r.EnergyFinal << std::endl;
  EXPECT_LT(r.MetricFinal, r.MetricInitial - 0.01);
  EXPECT_GT(r.LC2Final, r.LC2Initial);
}

namespace
{
/** Per vertebra (L2, L3, ... in label order), the TRE of the true global
 * pose and of the groupwise result started there, on the full phantom with
 * the ultrasound's spine bent by `degrees` of flexion about the joints
 * (spinereg phantom --curve-change, seed 4), the library's defaults. */
struct CurveChangeResult
{
  std::vector<std::string> Names;
  std::vector<double>      Rigid, Groupwise;
};
CurveChangeResult
RegisterCurveChange(const std::string & levels, double degrees)
{
  using namespace itk::spinereg;
  PhantomCaseOptions o;
  o.Preset = "full";
  o.DetectorSize = 48; // the X-rays are not used here
  o.DetectorSpacingMM = 6.4;
  o.MaterialSpacingMM = 4.0;
  o.Levels = levels;
  o.Seed = 4;
  o.CurveChangeDegrees = degrees;
  const std::string dir =
    std::string(::testing::TempDir()) + "/spinereg_gw_curve_" + levels + "_" + std::to_string(::getpid());
  spinereg::WriteGroupwisePhantomCase(dir, o);
  const PhantomCase                      pc = ReadPhantomCase(dir);
  const auto &                           truth = pc.Truth;
  UltrasoundGroupwiseRegistrationOptions opt;
  opt.RigidInitialization = false;
  opt.Seed = 2;
  const auto        r = RegisterUltrasoundGroupwise(pc.CT, pc.US, pc.Beam, pc.Labels, truth.Global, opt);
  CurveChangeResult out;
  for (const auto & info : ComputeLabelInfo(pc.Labels))
  {
    const auto * t = truth.Vertebrae.at(info.Label).GetPointer();
    const auto   world = CornersInWorld(t, info.Corners);
    out.Names.push_back(VertebraName(info.Label));
    out.Rigid.push_back(ComputeTargetRegistrationError(truth.Global, t, world));
    out.Groupwise.push_back(
      ComputeTargetRegistrationError(r.Vertebrae->GetTransform(r.Vertebrae->GetBlockOfLabel(info.Label)), t, world));
    std::cout << out.Names.back() << ": rigid TRE " << out.Rigid.back() << " mm, groupwise " << out.Groupwise.back()
              << " mm" << std::endl;
  }
  std::cout << "groupwise " << r.GroupwiseSeconds << " s, " << r.Evaluations << " evaluations, LC2 " << r.LC2Initial
            << " -> " << r.LC2Final << ", E " << r.EnergyInitial << " -> " << r.EnergyFinal << ", "
            << r.VertebraeChained.size() << " vertebrae started at their neighbour's pose" << std::endl;
  std::filesystem::remove_all(dir);
  return out;
}

/** `vertebrae` vertebrae, every one under 5 mm, and the sum of their TREs
 * below `fraction` of the rigid pose's. */
void
ExpectBendRecovered(const CurveChangeResult & r, size_t vertebrae, double fraction)
{
  ASSERT_EQ(r.Names.size(), vertebrae);
  double rigid = 0.0, groupwise = 0.0;
  for (size_t v = 0; v < vertebrae; ++v)
  {
    EXPECT_LT(r.Groupwise[v], 5.0) << r.Names[v];
    rigid += r.Rigid[v];
    groupwise += r.Groupwise[v];
  }
  EXPECT_LT(groupwise, fraction * rigid);
}
} // namespace

// A change of curvature on the full phantom (spinereg phantom --curve-change):
// the ultrasound shows L2-L4 bent by 20 deg of flexion about the joints
// (bending and twist +-2 deg per joint), the CT the spine as scanned; the
// springs rest in the CT's own shape (nothing of the answer), and the
// groupwise step starts at the true global pose (an ideal rigid result).
// The sum of the TREs must fall below 0.7 of the rigid pose's and every
// vertebra end under 5 mm. The 3 mm is not reached here (SpineReg's
// own ultrasound moves bone in still tissue, and the vertebrae end some 3.5
// mm off; the 10-start table in docs/results/groupwise.md).
TEST(GroupwisePhantom, RecoversACurvatureChangeBetterThanRigid)
{
  const auto r = RegisterCurveChange("L2-L4", 20.0);
  ExpectBendRecovered(r, 3, 0.7);
}

// The whole lumbar spine bent by 20 deg over its four joints (the clinical
// change between a supine CT and a prone operation; the phantom's ultrasound
// sweeps L1-L5): from the true global pose L1 and L5 are 10-11 mm off, L2
// and L4 4-5 mm, L3 at its pose. Every vertebra must end under 5 mm and the
// sum of the TREs below 0.6 of the rigid pose's (4.0 / 3.5 / 0.9 / 2.0 /
// 4.0 mm, 0.48 of it, when written).
TEST(GroupwisePhantom, RecoversAWholeLumbarCurvatureChange)
{
  const auto r = RegisterCurveChange("L1-L5", 20.0);
  ExpectBendRecovered(r, 5, 0.6);
}
