/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// spinereg_gw_scan CASE_DIR [--margin MM] [--fill HU] [--smooth F] [--background] [--gel HU]: LC2 of the
// recomposed CT at the case's global (rigid) pose and at its true
// per-vertebra poses, on evaluation grids 1, 2 and 4 times coarser than the
// ultrasound, the rigid LC2Metric at the global pose (the whole CT, no
// compositing) for comparison, and the biomechanical energy E of the true poses (diagnosis: where the groupwise
// similarity's optimum lies on a phantom case). --margin: box margin (default 3 mm);
// --fill: a fixed fill value instead of the automatic one; --smooth: coarse
// grids sample a CT smoothed by F (s - 1) ultrasound voxels (as the
// registration's CoarseSmoothingFactor; default 0.5); --background: the soft
// tissue stays at the global pose, each block carries only its vertebra;
// --result DIR: also LC2 at a groupwise result (DIR/vertebra_<label>.tfm), and
// DIR/rigid.tfm as the background of every groupwise value (as the registration);
// --line (with --result): LC2 along the straight parameter path from the true
// poses to the result's, all blocks together and each block alone;
// --scan: at shrink 2 (--scan-shrink S), 1D scans through the truth of every block parameter and
// of the background pose; --patch R: patch-wise groupwise LC2 with radius R;
// --gel HU: CT voxels below -500 HU set to HU (as the registration's coupling
// gel; this tool replaces all air, the registration only the outside air);
// --ig-patch-mm MM: the registration's default measure instead, intensity-gradient
// beam patches of half-width MM (GroupwiseLC2Metric::UseIntensityGradientPatchLC2),
// with the outside air as coupling gel; --ig-magnitude / --ig-beam: with it, one
// gradient feature instead of both; --ig-echo MM: with the
// bone-echo feature of that depth (GroupwiseLC2Metric::SetPatchEchoDepth). Only the case's us_levels are blocks.
#include "itkBiomechanicalConstraintTerm.h"
#include "itkGroupwiseLC2Metric.h"
#include "itkLC2Metric.h"
#include "itkSmoothingRecursiveGaussianImageFilter.h"
#include "itkSpineRegCaseTruth.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegRigidPose.h"
#include "itkSpineRegUltrasoundRegistration.h"

#include "itkSpineRegEvaluationCase.h"

#include <algorithm>
#include <cmath>
#include <iostream>

int
main(int argc, char * argv[])
{
  using namespace itk::spinereg;
  if (argc < 2)
  {
    std::cerr << "usage: spinereg_gw_scan CASE_DIR [--margin MM] [--fill HU] [--smooth F] [--background] [--result "
                 "DIR [--line]] [--scan] [--scan-shrink S] [--gel HU] [--patch R]"
              << std::endl;
    return 2;
  }
  try
  {
    const std::string dir = argv[1];
    double margin = 3.0, fill = 0.0, smoothFactor = 0.5, gel = 1e30, scanShrink = 2, patch = 0, igPatchMM = 0,
           regionMM = 5, shellMM = 0, igEcho = 0;
    bool        fixedFill = false, background = false, tissueMoves = false, paramScan = false, line = false;
    std::string resultDir;
    auto        igFeatures = itk::spinereg::IntensityGradientPatchLC2::GradientFeatures::MagnitudeAndBeam;
    for (int i = 2; i < argc; ++i)
    {
      const std::string k = argv[i];
      if (k == "--background")
      {
        background = true;
        continue;
      }
      if (k == "--tissue-moves")
      {
        // With --result: no soft-tissue background (each box's soft tissue moves with its vertebra).
        tissueMoves = true;
        background = false;
        continue;
      }
      if (k == "--ig-magnitude" || k == "--ig-beam")
      {
        // With --ig-patch-mm: one gradient feature instead of both.
        igFeatures = k == "--ig-magnitude" ? itk::spinereg::IntensityGradientPatchLC2::GradientFeatures::Magnitude
                                           : itk::spinereg::IntensityGradientPatchLC2::GradientFeatures::Beam;
        continue;
      }
      if (k == "--scan")
      {
        paramScan = true;
        continue;
      }
      if (k == "--line")
      {
        line = true;
        continue;
      }
      if (i + 1 >= argc)
      {
        throw std::runtime_error(k + " needs a value");
      }
      if (k == "--result")
      {
        resultDir = argv[++i];
        background = background || !tissueMoves;
        continue;
      }
      const double v = std::stod(argv[++i]);
      if (k == "--margin")
        margin = v;
      else if (k == "--fill")
      {
        fill = v;
        fixedFill = true;
      }
      else if (k == "--smooth")
        smoothFactor = v;
      else if (k == "--gel")
        gel = v;
      else if (k == "--scan-shrink")
        scanShrink = v;
      else if (k == "--patch")
        patch = v;
      else if (k == "--ig-patch-mm")
        igPatchMM = v;
      else if (k == "--region-mm")
        regionMM = v;
      else if (k == "--shell")
        shellMM = v;
      else if (k == "--ig-echo")
        igEcho = v;
      else
        throw std::runtime_error("unknown option " + k);
    }
    auto ct = ReadImage<CTImageType>(dir + "/ct.nii.gz", "CT");
    if (gel < 1e29)
    {
      // Experiment: air (< -500 HU) replaced by the coupling gel's HU.
      for (size_t v = 0; v < ct->GetBufferedRegion().GetNumberOfPixels(); ++v)
      {
        float & h = ct->GetBufferPointer()[v];
        h = h < -500.0f ? static_cast<float>(gel) : h;
      }
    }
    if (igPatchMM > 0)
    {
      ct = ReplaceOutsideAirWithCouplingGel(ct, -500.0, 0.0);
    }
    auto labels = ReadImage<LabelImageType>(dir + "/labels.nii.gz", "labels");
    auto us = ReadImage<UltrasoundImageType>(dir + "/us.nii.gz", "ultrasound");
    auto truth = ReadCaseTruthDirectory(dir);
    if (!truth.ScoredLabels.empty())
    {
      // Only the vertebrae the ultrasound covers are blocks (as spinereg evaluate groupwise).
      const auto [lo, hi] = std::minmax_element(truth.ScoredLabels.begin(), truth.ScoredLabels.end());
      KeepScoredLevelsLabelled(labels, truth);
      for (auto it = truth.Vertebrae.begin(); it != truth.Vertebrae.end();)
      {
        it = (it->first >= *lo && it->first <= *hi) ? std::next(it) : truth.Vertebrae.erase(it);
      }
    }
    const itk::Vector<double, 3> beam = itk::spinereg::ReadCaseBeamDirection(dir);
    auto                         mask = UltrasoundMaskImageType::New();
    mask->CopyInformation(us);
    mask->SetRegions(us->GetLargestPossibleRegion());
    mask->Allocate();
    for (size_t v = 0; v < us->GetBufferedRegion().GetNumberOfPixels(); ++v)
    {
      mask->GetBufferPointer()[v] = us->GetBufferPointer()[v] != 0.0f;
    }
    const auto infos = ComputeLabelInfo(labels);
    for (unsigned shrink : { 1u, 2u, 4u })
    {
      if (paramScan && shrink != static_cast<unsigned>(scanShrink) && shrink != 1u)
      {
        continue;
      }
      CTImageType::ConstPointer levelCT = ct;
      const double              sigma = smoothFactor * (shrink - 1.0) * us->GetSpacing()[0];
      if (sigma > 0.0)
      {
        auto smooth = itk::SmoothingRecursiveGaussianImageFilter<CTImageType, CTImageType>::New();
        smooth->SetInput(ct);
        smooth->SetSigma(sigma);
        smooth->Update();
        levelCT = smooth->GetOutput();
      }
      auto rigid = itk::LC2Metric::New();
      rigid->SetFixedImage(us);
      rigid->SetFixedImageMask(mask);
      rigid->SetMovingImage(levelCT);
      auto global = ToRigidTransform(truth.Global, truth.Global->GetCenter());
      // With --result: the registration's background (its rigid.tfm) for every groupwise value.
      RigidTransformType::Pointer bgPose = global;
      if (!resultDir.empty())
      {
        bgPose = ReadRigidTransform(resultDir + "/rigid.tfm");
      }
      rigid->SetMovingTransform(global);
      rigid->SetBeamDirection(beam);
      rigid->SetEvaluationShrinkFactor(shrink);
      rigid->SetFitBoneInterfaceValue(true); // as the groupwise metric and the registration
      rigid->Initialize();
      const double rigidLC2 = -rigid->GetValue();
      auto         p = itk::VertebraRigidParameterization::New();
      p->InitializeFromPose(infos, truth.Global);
      auto m = itk::GroupwiseLC2Metric::New();
      m->SetFixedImage(us);
      m->SetFixedImageMask(mask);
      m->SetMovingImage(levelCT);
      m->SetBoxMarginMM(margin);
      if (background)
      {
        m->SetBackgroundTransform(bgPose);
      }
      if (fixedFill)
      {
        m->SetAutomaticFillValue(false);
        m->SetFillValue(fill);
      }
      m->SetLabelImage(labels);
      if (patch > 0)
      {
        m->SetUsePatchLC2(true);
        m->SetPatchRadius(static_cast<unsigned>(patch));
      }
      if (igPatchMM > 0)
      {
        m->SetUseIntensityGradientPatchLC2(true);
        m->SetPatchGradientFeatures(igFeatures);
        m->SetPatchEchoDepth(igEcho);
        m->SetPatchRegionMarginMM(regionMM);
        m->SetTissueShellMM(shellMM);
        m->SetPatchRadius(std::max(1u, static_cast<unsigned>(std::lround(igPatchMM / (shrink * us->GetSpacing()[0])))));
      }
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
      const double atTruth = -m->GetValue();
      if (shrink == 1u)
      {
        // The biomechanical energy of the true poses (CT rest pose, default
        // stiffness): BCLC2 = LC2 - sigma E pays sigma E for the truth.
        auto term = itk::BiomechanicalConstraintTerm::New();
        term->SetParameterization(p);
        std::vector<itk::BiomechanicalConstraintTerm::PointType> centers;
        for (const auto & info : infos)
        {
          centers.push_back(info.Centroid);
        }
        term->SetCenters(centers);
        term->Initialize();
        std::cout << "biomechanical energy E at the true per-vertebra poses " << term->GetValue() << std::endl;
        // What a perfect rigid result (the global pose) leaves per vertebra.
        std::cout << "TRE of the global pose per vertebra (mm):";
        for (const auto & info : infos)
        {
          const auto *  t = truth.Vertebrae.at(info.Label).GetPointer();
          auto          inv = InvertRigid(t);
          PointListType world;
          for (const auto & c : info.Corners)
          {
            world.push_back(inv->TransformPoint(c));
          }
          std::cout << " " << VertebraName(info.Label) << " " << ComputeTargetRegistrationError(truth.Global, t, world);
        }
        std::cout << std::endl;
      }
      std::cout << "shrink " << shrink << ": LC2 at the global pose " << atRigid << ", at the true per-vertebra poses "
                << atTruth << " (alpha " << m->GetLastResult().Alpha << ", beta " << m->GetLastResult().Beta << ", N "
                << m->GetLastResult().NumberOfVoxels << "); rigid LC2Metric at the global pose " << rigidLC2
                << std::endl;
      if (paramScan && shrink == static_cast<unsigned>(scanShrink))
      {
        // Noise-free 1D scans through the truth: each block's 6 parameters
        // (the others at the truth), then the background pose's (blocks at the truth).
        const auto                truthParams = p->GetParameters();
        const std::vector<double> steps{ -4, -2, -1, 0, 1, 2, 4 };
        const char *              names[6] = { "rx", "ry", "rz", "tx", "ty", "tz" };
        for (unsigned b = 0; b < p->GetNumberOfBlocks(); ++b)
        {
          for (unsigned q = 0; q < 6; ++q)
          {
            std::cout << "  scan vertebra " << p->GetLabel(b) << " " << names[q] << " (deg|mm):";
            for (double st : steps)
            {
              auto x = truthParams;
              x[6 * b + q] += q < 3 ? st * M_PI / 180.0 : st;
              p->SetParameters(x);
              std::cout << " " << st << ":" << -m->GetValue();
            }
            std::cout << std::endl;
          }
        }
        p->SetParameters(truthParams);
        const auto bgParams = bgPose->GetParameters();
        for (unsigned q = 0; q < 6; ++q)
        {
          std::cout << "  scan background " << names[q] << " (deg|mm):";
          for (double st : steps)
          {
            auto bg = ToRigidTransform(bgPose, bgPose->GetCenter());
            auto x = bgParams;
            x[q] += q < 3 ? 2.0 * st * M_PI / 180.0 : 2.0 * st;
            bg->SetParameters(x);
            m->SetBackgroundTransform(bg);
            m->Initialize();
            rigid->SetMovingTransform(bg);
            rigid->Initialize();
            std::cout << " " << 2.0 * st << ":" << -m->GetValue() << "/" << -rigid->GetValue();
          }
          std::cout << "   (groupwise at the true blocks / rigid LC2Metric)" << std::endl;
        }
        m->SetBackgroundTransform(bgPose);
        m->Initialize();
      }
      if (!resultDir.empty())
      {
        auto                                     r = itk::VertebraRigidParameterization::ReadTransforms(resultDir, ls);
        std::vector<RigidTransformType::Pointer> rt;
        for (unsigned b = 0; b < r->GetNumberOfBlocks(); ++b)
        {
          rt.push_back(ToRigidTransform(r->GetTransform(b), p->GetTransform(p->GetBlockOfLabel(ls[b]))->GetCenter()));
        }
        const auto truthParams = p->GetParameters();
        p->SetBlocks(ls, rt);
        const double atResult = -m->GetValue();
        std::cout << "  at the result's per-vertebra poses " << atResult << " (background: " << resultDir
                  << "/rigid.tfm)" << std::endl;
        if (line)
        {
          // The straight parameter path truth -> result: all blocks together,
          // then each block alone (the others at the truth).
          const auto                resultParams = p->GetParameters();
          const std::vector<double> ws{ 0.0, 0.25, 0.5, 0.75, 1.0 };
          for (int b = -1; b < static_cast<int>(p->GetNumberOfBlocks()); ++b)
          {
            std::cout << "  line truth->result, "
                      << (b < 0 ? std::string("all blocks") : "vertebra " + std::to_string(p->GetLabel(b))) << ":";
            for (double w : ws)
            {
              auto x = truthParams;
              for (unsigned q = 0; q < x.GetSize(); ++q)
              {
                if (b < 0 || static_cast<int>(q / 6) == b)
                {
                  x[q] = (1.0 - w) * truthParams[q] + w * resultParams[q];
                }
              }
              p->SetParameters(x);
              std::cout << " " << w << ":" << -m->GetValue();
            }
            std::cout << std::endl;
          }
          p->SetParameters(resultParams);
        }
      }
    }
  }
  catch (const std::exception & e)
  {
    std::cerr << "spinereg_gw_scan: " << e.what() << std::endl;
    return 1;
  }
  return 0;
}
