/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef SpineRegExampleCase_h
#define SpineRegExampleCase_h

// What the tutorial programs share: the case directory they run on (the
// small synthetic phantom, written when the directory does not hold a case
// yet), read back from its files; the centre of the spine about which they
// displace the start; and the error they report.
#include "itkSpineRegCaseTruth.h"
#include "itkSpineRegEvaluationCase.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegPhantomCase.h"
#include "itkSpineRegRigidPose.h"
#include "itkUltrasoundAcquisitionSimulator.h"
#include "itkXRayViewGeometry.h"


#include <string>
#include <vector>

namespace spinereg_example
{
using namespace itk::spinereg;

/** The options of the small synthetic case (`spinereg phantom --preset small --seed <seed>`). */
inline PhantomCaseOptions
SmallPhantom(unsigned seed)
{
  PhantomCaseOptions phantom;
  phantom.Preset = "small";
  phantom.Seed = seed;
  return phantom;
}

/** A case for X-ray registration, as `spinereg phantom` writes it: the CT
 * (HU), its vertebra labels, the X-rays of the views "ap" and "lat" with
 * their geometry (view_*.json), and the ground truth (truth.json). */
struct XRayCase
{
  CTImageType::Pointer                           CT;
  LabelImageType::Pointer                        Labels;
  std::vector<ProjectionImageType::ConstPointer> XRays;
  std::vector<itk::XRayViewGeometry>             Views;
  CaseTruth                                      Truth;
};

/** Writes the phantom case into caseDir unless it holds a CT already, then
 * reads the case. */
inline XRayCase
ReadXRayCase(const std::string & caseDir, const PhantomCaseOptions & phantom)
{
  if (!FileIsReadable(caseDir + "/ct.nii.gz"))
  {
    WritePhantomCase(caseDir, phantom);
  }
  XRayCase c;
  c.CT = ReadImage<CTImageType>(caseDir + "/ct.nii.gz", "CT");
  c.Labels = ReadImage<LabelImageType>(caseDir + "/labels.nii.gz", "labels");
  for (const std::string v : { "ap", "lat" })
  {
    c.Views.push_back(itk::XRayViewGeometry::ReadJSON(caseDir + "/view_" + v + ".json"));
    c.XRays.push_back(ReadImage<ProjectionImageType>(caseDir + "/xray_" + v + ".mha", "X-ray " + v).GetPointer());
  }
  c.Truth = ReadCaseTruth(caseDir + "/truth.json");
  return c;
}

/** A case for ultrasound registration: the CT, its labels, the 3D
 * ultrasound (us.nii.gz), the probe's beam direction in the ultrasound's
 * world (us.json) and the ground truth. */
struct UltrasoundCase
{
  // spinereg::UltrasoundImageType, which needs the Ultrasound module; the
  // X-ray examples include this header too.
  using UltrasoundImageType = itk::Image<float, 3>;

  CTImageType::Pointer         CT;
  LabelImageType::Pointer      Labels;
  UltrasoundImageType::Pointer Ultrasound;
  itk::Vector<double, 3>       Beam;
  CaseTruth                    Truth;
};

/** Writes the phantom case and its ultrasound into caseDir unless it holds
 * an ultrasound already, then reads the case. */
inline UltrasoundCase
ReadUltrasoundCase(const std::string & caseDir, const PhantomCaseOptions & phantom)
{
  if (!FileIsReadable(caseDir + "/us.nii.gz"))
  {
    WritePhantomCase(caseDir, phantom);
    WriteUltrasoundCase(caseDir, phantom);
  }
  UltrasoundCase c;
  c.CT = ReadImage<CTImageType>(caseDir + "/ct.nii.gz", "CT");
  c.Labels = ReadImage<LabelImageType>(caseDir + "/labels.nii.gz", "labels");
  c.Ultrasound = ReadImage<UltrasoundCase::UltrasoundImageType>(caseDir + "/us.nii.gz", "ultrasound");
  c.Truth = ReadCaseTruth(caseDir + "/truth.json");
  c.Beam = ReadCaseBeamDirection(caseDir);
  return c;
}

/** The centre of the spine (the mean of the vertebrae's centroids) in the
 * world, where `pose` (world -> CT) puts it. */
inline itk::Point<double, 3>
SpineCentreInWorld(const std::vector<LabelInfo> & info, const RigidTransformType * pose)
{
  itk::Point<double, 3> centreCT;
  centreCT.Fill(0.0);
  for (const auto & i : info)
  {
    for (unsigned d = 0; d < 3; ++d)
    {
      centreCT[d] += i.Centroid[d] / info.size();
    }
  }
  return InvertRigid(pose)->TransformPoint(centreCT);
}

/** The protocol's target registration error of one vertebra: the RMS
 * distance over the 8 corners of its bounding box between where `estimate`
 * and the true pose `truth` (both world -> CT) put them. */
inline double
VertebraTRE(const LabelInfo & vertebra, const RigidTransformType * truth, const itk::Transform<double, 3, 3> * estimate)
{
  auto          inverse = InvertRigid(truth);
  PointListType corners;
  for (const auto & c : vertebra.Corners)
  {
    corners.push_back(inverse->TransformPoint(c));
  }
  return ComputeTargetRegistrationError(estimate, truth, corners);
}

/** The true pose of a vertebra: its own when the truth has one, else the spine's. */
inline const RigidTransformType *
TruePose(const CaseTruth & truth, int label)
{
  return truth.Vertebrae.count(label) ? truth.Vertebrae.at(label).GetPointer() : truth.Global.GetPointer();
}
} // namespace spinereg_example

#endif
