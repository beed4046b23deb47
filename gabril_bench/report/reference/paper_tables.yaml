source: GABRIL paper (shared/paper/GABRIL-paper.tex), Tables I (normal) and II (confounded);
  mean score over 8 seeds x 100 episodes; ABC as fractions
methods:
- bc
- visarl
- agil
- contrastive
- cgl
- gril
- gabril
- gmd
- gmd+gabril
- oreo
- oreo+gabril
tables:
  normal:
    scores:
      Alien:
        bc: 1395.1
        visarl: 1484.8
        agil: 1518.1
        contrastive: 1459.5
        cgl: 1485.9
        gril: 1609.7
        gabril: 1576.2
        gmd: 1999.9
        gmd+gabril: 2055.0
        oreo: 1614.1
        oreo+gabril: 1765.5
      Assault:
        bc: 985.0
        visarl: 940.3
        agil: 997.8
        contrastive: 999.0
        cgl: 985.8
        gril: 1002.6
        gabril: 951.0
        gmd: 937.5
        gmd+gabril: 1008.0
        oreo: 1020.4
        oreo+gabril: 1087.8
      Asterix:
        bc: 645.4
        visarl: 482.5
        agil: 685.4
        contrastive: 622.8
        cgl: 601.7
        gril: 649.4
        gabril: 701.9
        gmd: 717.8
        gmd+gabril: 782.4
        oreo: 709.2
        oreo+gabril: 708.9
      Breakout:
        bc: 6.8
        visarl: 1.6
        agil: 6.2
        contrastive: 5.9
        cgl: 6.7
        gril: 9.8
        gabril: 8.2
        gmd: 8.6
        gmd+gabril: 10.6
        oreo: 6.2
        oreo+gabril: 7.9
      ChopperCommand:
        bc: 3046.0
        visarl: 2226.8
        agil: 2470.0
        contrastive: 3057.5
        cgl: 3106.8
        gril: 2883.2
        gabril: 3313.2
        gmd: 2839.6
        gmd+gabril: 3690.8
        oreo: 3242.7
        oreo+gabril: 3297.0
      DemonAttack:
        bc: 733.9
        visarl: 553.8
        agil: 830.0
        contrastive: 786.4
        cgl: 733.3
        gril: 777.3
        gabril: 1122.7
        gmd: 491.4
        gmd+gabril: 1166.1
        oreo: 1080.3
        oreo+gabril: 1562.9
      Enduro:
        bc: 318.7
        visarl: 299.3
        agil: 323.2
        contrastive: 319.7
        cgl: 319.1
        gril: 313.7
        gabril: 315.3
        gmd: 330.1
        gmd+gabril: 321.3
        oreo: 337.1
        oreo+gabril: 305.5
      Freeway:
        bc: 22.43
        visarl: 23.16
        agil: 24.08
        contrastive: 22.41
        cgl: 22.46
        gril: 22.6
        gabril: 22.59
        gmd: 22.88
        gmd+gabril: 22.85
        oreo: 22.48
        oreo+gabril: 22.94
      Frostbite:
        bc: 1652.0
        visarl: 1761.6
        agil: 1901.8
        contrastive: 1569.0
        cgl: 1575.9
        gril: 1668.8
        gabril: 1887.7
        gmd: 2416.3
        gmd+gabril: 2008.8
        oreo: 1970.9
        oreo+gabril: 2013.4
      MsPacman:
        bc: 1958.9
        visarl: 2419.1
        agil: 2275.1
        contrastive: 1813.1
        cgl: 2049.6
        gril: 2030.9
        gabril: 1995.4
        gmd: 2505.3
        gmd+gabril: 2298.8
        oreo: 2317.4
        oreo+gabril: 2275.2
      Phoenix:
        bc: 2897.6
        visarl: 1838.2
        agil: 2721.3
        contrastive: 2931.4
        cgl: 2854.2
        gril: 2510.5
        gabril: 3781.4
        gmd: 2616.3
        gmd+gabril: 4464.8
        oreo: 4404.0
        oreo+gabril: 4492.5
      Qbert:
        bc: 8645.8
        visarl: 7929.6
        agil: 8393.2
        contrastive: 9145.9
        cgl: 8515.0
        gril: 8901.2
        gabril: 9305.9
        gmd: 9258.4
        gmd+gabril: 7238.8
        oreo: 10084.6
        oreo+gabril: 11022.7
      RoadRunner:
        bc: 13118.4
        visarl: 12579.8
        agil: 14129.8
        contrastive: 15040.4
        cgl: 15590.8
        gril: 13865.2
        gabril: 12759.2
        gmd: 13597.5
        gmd+gabril: 13222.4
        oreo: 15621.9
        oreo+gabril: 13128.0
      Seaquest:
        bc: 506.3
        visarl: 601.0
        agil: 582.0
        contrastive: 555.4
        cgl: 526.1
        gril: 591.8
        gabril: 674.9
        gmd: 560.4
        gmd+gabril: 690.7
        oreo: 463.9
        oreo+gabril: 599.7
      UpNDown:
        bc: 5661.5
        visarl: 4407.1
        agil: 5461.4
        contrastive: 5853.0
        cgl: 5714.9
        gril: 5610.2
        gabril: 6258.1
        gmd: 6527.8
        gmd+gabril: 6543.7
        oreo: 5531.2
        oreo+gabril: 6029.7
    abc:
      mean:
        bc: 0.0
        visarl: -0.118
        agil: 0.035
        contrastive: 0.013
        cgl: 0.014
        gril: 0.052
        gabril: 0.13
        gmd: 0.096
        gmd+gabril: 0.227
        oreo: 0.13
        oreo+gabril: 0.219
      median:
        bc: 0.0
        visarl: -0.061
        agil: 0.062
        contrastive: 0.012
        cgl: 0.001
        gril: 0.018
        gabril: 0.088
        gmd: 0.071
        gmd+gabril: 0.212
        oreo: 0.099
        oreo+gabril: 0.161
  confounded:
    scores:
      Alien:
        bc: 1002.2
        visarl: 1269.2
        agil: 1408.7
        contrastive: 905.7
        cgl: 916.8
        gril: 1088.9
        gabril: 1148.8
        gmd: 1577.5
        gmd+gabril: 1360.8
        oreo: 830.8
        oreo+gabril: 1367.8
      Assault:
        bc: 730.4
        visarl: 721.3
        agil: 723.7
        contrastive: 705.5
        cgl: 720.6
        gril: 728.3
        gabril: 773.0
        gmd: 681.7
        gmd+gabril: 722.8
        oreo: 707.6
        oreo+gabril: 1051.9
      Asterix:
        bc: 514.1
        visarl: 503.3
        agil: 656.7
        contrastive: 493.7
        cgl: 486.8
        gril: 506.0
        gabril: 689.9
        gmd: 595.1
        gmd+gabril: 598.1
        oreo: 609.7
        oreo+gabril: 616.4
      Breakout:
        bc: 5.0
        visarl: 1.3
        agil: 3.3
        contrastive: 5.0
        cgl: 4.8
        gril: 8.6
        gabril: 7.9
        gmd: 5.1
        gmd+gabril: 10.0
        oreo: 3.5
        oreo+gabril: 7.1
      ChopperCommand:
        bc: 2270.0
        visarl: 2242.5
        agil: 2547.0
        contrastive: 2511.0
        cgl: 2337.5
        gril: 2489.0
        gabril: 2759.0
        gmd: 2768.3
        gmd+gabril: 2933.0
        oreo: 2577.0
        oreo+gabril: 2818.0
      DemonAttack:
        bc: 263.2
        visarl: 301.5
        agil: 318.3
        contrastive: 309.0
        cgl: 251.7
        gril: 270.2
        gabril: 436.7
        gmd: 182.4
        gmd+gabril: 313.4
        oreo: 492.1
        oreo+gabril: 578.0
      Enduro:
        bc: 291.0
        visarl: 262.3
        agil: 294.1
        contrastive: 289.2
        cgl: 282.6
        gril: 252.8
        gabril: 306.8
        gmd: 295.0
        gmd+gabril: 303.4
        oreo: 308.5
        oreo+gabril: 311.9
      Freeway:
        bc: 22.14
        visarl: 22.65
        agil: 22.98
        contrastive: 22.26
        cgl: 22.66
        gril: 22.67
        gabril: 22.77
        gmd: 22.71
        gmd+gabril: 22.96
        oreo: 22.82
        oreo+gabril: 23.2
      Frostbite:
        bc: 990.7
        visarl: 1383.5
        agil: 1266.9
        contrastive: 939.1
        cgl: 1007.8
        gril: 1311.3
        gabril: 1601.9
        gmd: 1675.5
        gmd+gabril: 1486.8
        oreo: 1116.4
        oreo+gabril: 1295.1
      MsPacman:
        bc: 1435.1
        visarl: 1587.1
        agil: 1443.8
        contrastive: 1320.5
        cgl: 1360.6
        gril: 1476.8
        gabril: 1637.3
        gmd: 1905.5
        gmd+gabril: 1811.1
        oreo: 1520.3
        oreo+gabril: 1621.1
      Phoenix:
        bc: 1638.4
        visarl: 1061.2
        agil: 1401.4
        contrastive: 1539.0
        cgl: 1662.1
        gril: 1396.1
        gabril: 2006.9
        gmd: 992.4
        gmd+gabril: 2080.3
        oreo: 2022.0
        oreo+gabril: 2191.7
      Qbert:
        bc: 3597.1
        visarl: 3979.2
        agil: 3434.7
        contrastive: 3709.6
        cgl: 4961.0
        gril: 4536.9
        gabril: 5839.8
        gmd: 4970.5
        gmd+gabril: 5679.6
        oreo: 4507.9
        oreo+gabril: 4509.8
      RoadRunner:
        bc: 9177.3
        visarl: 7452.8
        agil: 10843.6
        contrastive: 10133.7
        cgl: 8630.4
        gril: 11340.8
        gabril: 9165.7
        gmd: 15600.0
        gmd+gabril: 14909.0
        oreo: 9818.8
        oreo+gabril: 8160.0
      Seaquest:
        bc: 405.8
        visarl: 472.4
        agil: 464.0
        contrastive: 415.8
        cgl: 406.9
        gril: 520.3
        gabril: 567.7
        gmd: 468.3
        gmd+gabril: 557.8
        oreo: 388.9
        oreo+gabril: 496.7
      UpNDown:
        bc: 4270.2
        visarl: 4255.6
        agil: 4578.6
        contrastive: 4312.4
        cgl: 4438.1
        gril: 4897.6
        gabril: 4273.8
        gmd: 5089.4
        gmd+gabril: 5300.0
        oreo: 5246.0
        oreo+gabril: 5430.5
    abc:
      mean:
        bc: 0.0
        visarl: -0.014
        agil: 0.08
        contrastive: 0.006
        cgl: 0.008
        gril: 0.128
        gabril: 0.271
        gmd: 0.179
        gmd+gabril: 0.327
        oreo: 0.113
        oreo+gabril: 0.293
      median:
        bc: 0.0
        visarl: -0.003
        agil: 0.072
        contrastive: -0.003
        cgl: -0.013
        gril: 0.086
        gabril: 0.215
        gmd: 0.158
        gmd+gabril: 0.27
        oreo: 0.07
        oreo+gabril: 0.254
