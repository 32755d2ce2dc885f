/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// Example 06: reconstruct a vertebra from two X-rays as radiative Gaussians,
// then register the reconstruction to the CT in 3D.
//
// RadGS-Reg (Shen et al. 2025) turns 2D/3D registration into 3D/3D: a set of
// 3D Gaussians (density, centre, orientation, three scales each) is fitted so
// that its X-ray line integrals, which are closed-form for Gaussians, match
// the AP and lateral X-rays; the set is then voxelized and registered rigidly
// to the CT vertebra with ITK's v4 framework. The paper predicts the Gaussians
// with a trained network; without training data SpineReg takes the
// patient-specific route: fit Gaussians to the CT vertebra before surgery (the
// prior), place them at the initial pose and refine them against the X-rays.
//
// Usage: Example06_GaussianReconstruction [caseDir] [reconstruction.nii.gz]
#include "SpineRegExampleCase.h"
#include "itkRadiativeGaussianPriorFit.h"
#include "itkRadiativeGaussianRegistration.h"

#include "itkLinearInterpolateImageFunction.h"
#include "itkResampleImageFilter.h"

#include <iomanip>
#include <iostream>

using namespace spinereg_example;

int
main(int argc, char * argv[])
{
  const std::string caseDir = argc > 1 ? argv[1] : "case";
  const std::string output = argc > 2 ? argv[2] : "reconstruction.nii.gz";
  try
  {
    // 1. The data: CT, labels, the two X-rays with their views, the truth.
    //    (ReadXRayCase, SpineRegExampleCase.h, writes the small phantom first
    //    when caseDir holds no case.)
    const XRayCase data = ReadXRayCase(caseDir, SmallPhantom(6));
    const auto &   ct = data.CT;
    const auto &   labels = data.Labels;
    const int      level = VertebraLabelFromName("L3");
    const auto     info = GetLabelInfo(labels, level);
    const auto *   pose = TruePose(data.Truth, level);

    // 2. The prior (preoperative): Gaussians fitted to the attenuation of L3
    //    in excess of water (an X-ray shows bone against soft tissue, so the
    //    route works with mu_water HU / 1000, the excess over water), scored by
    //    PSNR and SSIM of the voxelized set against that attenuation.
    GaussianRegistrationOptions options;
    const auto                  prior = FitRadiativeGaussianPrior(ct, labels, level, options.PriorFit);
    std::cout << std::fixed << std::setprecision(3) << "prior: " << prior.Gaussians.GetNumberOfGaussians()
              << " Gaussians fitted to " << VertebraName(level) << " in " << prior.Seconds << " s, PSNR " << prior.PSNR
              << " dB, SSIM " << prior.SSIM << "\n";
    options.Prior = prior.Gaussians;

    // 3. A start 5 mm / 4 degrees from the truth, about the vertebra's centre.
    const auto   centreWorld = InvertRigid(pose)->TransformPoint(info.Centroid);
    const double deg = itk::Math::pi / 180.0;
    auto start = ComposeRigid(pose, MakeRigidTransform(centreWorld, 3 * deg, -2 * deg, 4 * deg, 4.0, -3.0, 2.0));

    // 4. Reconstruct and register: the prior's pose is fitted to the X-rays
    //    first (NCC of the Gaussian projections), then every Gaussian is
    //    refined (L1 + D-SSIM against the X-rays, TV, a pull towards the
    //    prior), the set is voxelized on a world grid and registered to the CT
    //    vertebra with ITK's v4 rigid registration.
    const auto result = RegisterGaussian(ct, labels, level, data.XRays, data.Views, start, options);
    std::cout << "reconstruction: " << result.ReconstructionSeconds << " s, projection SSIM " << result.ProjectionSSIM
              << ", pose loss " << result.PoseLossInitial << " -> " << result.PoseLossFinal << "\n";
    std::cout << "3D/3D registration: " << result.RegistrationSeconds << " s, metric " << result.MetricInitial << " -> "
              << result.MetricFinal << "\n";

    // 5. Compare the reconstruction with the truth: the CT vertebra's
    //    attenuation seen through the true pose, on the reconstruction's grid.
    auto target = ComputeVertebraAttenuation(ct, labels, level, options.PriorFit.MuWater, 4.0, 0.0);
    using ResampleType = itk::ResampleImageFilter<DensityImageType, DensityImageType>;
    auto resample = ResampleType::New();
    resample->SetInput(target);
    resample->SetTransform(pose);
    resample->SetInterpolator(itk::LinearInterpolateImageFunction<DensityImageType, double>::New());
    resample->SetOutputParametersFromImage(result.Reconstruction);
    resample->SetDefaultPixelValue(0.0f);
    resample->Update();
    std::cout << "reconstruction against the truth: PSNR "
              << ComputeImagePSNR(result.Reconstruction, resample->GetOutput()) << " dB, SSIM "
              << ComputeImageSSIM(result.Reconstruction, resample->GetOutput()) << "\n";

    // 6. The error of the registered pose (TRE over the vertebra's box corners).
    auto          inverse = InvertRigid(pose);
    PointListType corners;
    for (const auto & c : info.Corners)
    {
      corners.push_back(inverse->TransformPoint(c));
    }
    const double before = ComputeTargetRegistrationError(start, pose, corners);
    const double after = ComputeTargetRegistrationError(result.Transform, pose, corners);
    std::cout << "TRE of " << VertebraName(level) << ": " << before << " mm at the start, " << after
              << " mm after registration (" << result.Seconds << " s)\n";
    if (after < before)
    {
      std::cout << "the registration moved the vertebra closer to the truth\n";
    }

    // 7. Write the voxelized reconstruction (world grid) and the truth on its grid.
    WriteImageAtomic(result.Reconstruction.GetPointer(), output);
    WriteImageAtomic(resample->GetOutput(), caseDir + "/reconstruction_truth.nii.gz");
    std::cout << "wrote " << output << "\n";
  }
  catch (const itk::ExceptionObject & e)
  {
    std::cerr << "Example06_GaussianReconstruction: " << e.GetDescription() << std::endl;
    return 1;
  }
  return 0;
}
